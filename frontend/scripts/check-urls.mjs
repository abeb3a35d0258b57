// Fails when the production build (dist/) names an external URL: the app must load nothing
// from outside the server's origin (no CDN, no web fonts). The only http:// strings allowed
// are the XML namespace names that Preact uses for SVG/MathML elements; they are identifiers,
// never fetched.
import { readdir, readFile } from "node:fs/promises";
import { join } from "node:path";
import { fileURLToPath } from "node:url";

const DIST = fileURLToPath(new URL("../dist/", import.meta.url));
const NAMESPACES = new Set([
  "http://www.w3.org/2000/svg",
  "http://www.w3.org/1999/xhtml",
  "http://www.w3.org/1998/Math/MathML",
  "http://www.w3.org/1999/xlink",
  "http://www.w3.org/XML/1998/namespace",
]);
const URL_RE = /(?:https?:)?\/\/[a-z0-9][a-z0-9.-]*\.[a-z]{2,}[^\s"'`)<>]*/gi;

async function files(dir) {
  const out = [];
  for (const e of await readdir(dir, { withFileTypes: true })) {
    const p = join(dir, e.name);
    if (e.isDirectory()) out.push(...(await files(p)));
    else out.push(p);
  }
  return out;
}

const bad = [];
for (const file of await files(DIST)) {
  const text = await readFile(file, "utf8");
  for (const m of text.matchAll(URL_RE)) if (!NAMESPACES.has(m[0])) bad.push(`${file}: ${m[0]}`);
}
if (bad.length) {
  console.error(`External URLs in the build:\n${bad.join("\n")}`);
  process.exit(1);
}
console.log("dist/: no external URLs");
