// The language switch in the top bar and on the login page.

import { LANGS, currentLang, setLang, t, type Lang } from "./i18n.ts";

/** English or German; the choice is kept for the next visit. */
export function LanguageSwitch() {
  return (
    <select
      class="lang"
      aria-label={t("Language")}
      data-testid="language"
      value={currentLang()}
      onChange={(e) => setLang(e.currentTarget.value as Lang)}
    >
      {LANGS.map((l) => (
        <option value={l.code} lang={l.code}>
          {l.name}
        </option>
      ))}
    </select>
  );
}
