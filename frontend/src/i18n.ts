// The web app's language: English or German. English text is the key (`t("Log out")`), so a
// string without a translation still reads in English; `test/i18n.test.ts` fails on any
// text passed to `t()` that German lacks. Dates and times follow the language's locale.
// Messages the server writes (errors, alert texts) stay as the server sends them.

import { DE } from "./locales/de.ts";

export type Lang = "en" | "de";
export const LANGS: { code: Lang; name: string }[] = [
  { code: "en", name: "English" },
  { code: "de", name: "Deutsch" },
];
const STORAGE_KEY = "labfleet.lang";

/** The user's choice if made, else the browser's first language we have, else English. */
export function chooseLang(stored: string | null, browser: readonly string[]): Lang {
  if (stored === "en" || stored === "de") return stored;
  for (const tag of browser) {
    const base = tag.toLowerCase().split("-")[0];
    if (base === "de" || base === "en") return base;
  }
  return "en";
}

function initialLang(): Lang {
  if (typeof window === "undefined") return "en";
  let stored: string | null = null;
  try {
    stored = window.localStorage.getItem(STORAGE_KEY);
  } catch {
    stored = null; // storage blocked: follow the browser
  }
  return chooseLang(stored, navigator.languages ?? [navigator.language]);
}

let lang: Lang = initialLang();
if (typeof document !== "undefined") document.documentElement.lang = lang;

export function currentLang(): Lang {
  return lang;
}

/** Switch the language: kept for the next visit; the page reloads so every string follows. */
export function setLang(next: Lang): void {
  try {
    window.localStorage.setItem(STORAGE_KEY, next);
  } catch {
    // storage blocked: the switch lasts for this page only
  }
  lang = next;
  location.reload();
}

/** `text` in the current language, with `{name}` placeholders filled from `params`. */
export function t(text: string, params?: Record<string, string | number>): string {
  return translate(lang, text, params);
}

export function translate(to: Lang, text: string, params?: Record<string, string | number>): string {
  const out = to === "de" ? (DE[text] ?? text) : text;
  if (!params) return out;
  return out.replace(/\{(\w+)\}/g, (whole, name: string) => (name in params ? String(params[name]) : whole));
}

/** Marks `text` for translation where it is defined (a table of labels); `t()` translates
 * it where it is shown. */
export function msg(text: string): string {
  return text;
}

/** The locale for dates, times and numbers: the browser's own where it speaks the chosen
 * language (en-US, de-AT, ...), else that language's usual one. */
export function locale(): string {
  const browser = typeof navigator === "undefined" ? "" : navigator.language;
  if (browser.toLowerCase().split("-")[0] === lang) return browser;
  return lang === "de" ? "de-DE" : "en-GB";
}
