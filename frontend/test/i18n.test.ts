// Every string the web app translates has a German text, and the dictionary holds no stale
// keys; placeholders survive translation; the language follows the browser unless chosen.
import { test } from "node:test";
import assert from "node:assert/strict";
import { readdirSync, readFileSync, statSync } from "node:fs";
import { join } from "node:path";
import { DE } from "../src/locales/de.ts";
import { chooseLang, translate } from "../src/i18n.ts";

const SRC = join(import.meta.dirname, "..", "..", "src");

function sources(dir: string): string[] {
  return readdirSync(dir).flatMap((name) => {
    const path = join(dir, name);
    if (statSync(path).isDirectory()) return name === "generated" || name === "locales" ? [] : sources(path);
    return /\.tsx?$/.test(name) ? [path] : [];
  });
}

function usedKeys(): Map<string, string> {
  const keys = new Map<string, string>();
  for (const path of sources(SRC)) {
    const text = readFileSync(path, "utf8");
    for (const m of text.matchAll(/\b(?:t|msg)\(\s*"((?:[^"\\]|\\.)*)"/g)) keys.set(JSON.parse(`"${m[1]}"`), path);
  }
  return keys;
}

test("every string the code translates has German", () => {
  const missing = [...usedKeys()].filter(([k]) => !(k in DE)).map(([k, path]) => `${k}  (${path})`);
  assert.deepEqual(missing, []);
});

test("the German dictionary has no key the code no longer uses", () => {
  const used = usedKeys();
  assert.deepEqual(Object.keys(DE).filter((k) => !used.has(k)), []);
});

test("placeholders are kept in every German text", () => {
  const names = (s: string) => [...s.matchAll(/\{(\w+)\}/g)].map((m) => m[1]).sort();
  for (const [en, de] of Object.entries(DE)) assert.deepEqual(names(de), names(en), en);
});

test("translate fills placeholders and falls back to English", () => {
  assert.equal(translate("de", "Floor {n}", { n: 2 }), "Etage 2");
  assert.equal(translate("en", "Floor {n}", { n: 2 }), "Floor 2");
  assert.equal(translate("de", "a text nobody translated"), "a text nobody translated");
});

test("the language: the user's choice, else the browser's, else English", () => {
  assert.equal(chooseLang(null, ["de-AT", "en"]), "de");
  assert.equal(chooseLang(null, ["fr-FR", "en-US"]), "en");
  assert.equal(chooseLang(null, ["fr-FR"]), "en");
  assert.equal(chooseLang("en", ["de-DE"]), "en");
  assert.equal(chooseLang("xx", ["de-DE"]), "de");
});
