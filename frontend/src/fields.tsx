// Form fields for the editor tables: a number input that keeps what is typed ("0.", "-")
// while the model holds numbers (NaN while the text is not a number), and a labelled cell;
// and the row a table shows while it has no rows.

import { useEffect, useState } from "preact/hooks";

export function parseNumber(text: string): number {
  const t = text.trim().replace(",", ".");
  return t === "" ? Number.NaN : Number(t);
}

const same = (a: number, b: number) => a === b || (Number.isNaN(a) && Number.isNaN(b));
const show = (v: number) => (Number.isFinite(v) ? String(v) : "");

export function NumberInput(props: {
  id: string;
  value: number;
  onChange: (v: number) => void;
  disabled?: boolean;
  class?: string;
  onFocus?: () => void;
}) {
  const [text, setText] = useState(show(props.value));
  useEffect(() => {
    if (!same(parseNumber(text), props.value)) setText(show(props.value));
  }, [props.value]);
  const bad = text.trim() !== "" && Number.isNaN(parseNumber(text));
  return (
    <input
      id={props.id}
      class={`num ${props.class ?? ""}${bad ? " invalid" : ""}`}
      inputMode="decimal"
      autoComplete="off"
      aria-invalid={bad || undefined}
      disabled={props.disabled}
      value={text}
      onFocus={props.onFocus}
      onInput={(e) => {
        const t = e.currentTarget.value;
        setText(t);
        props.onChange(parseNumber(t));
      }}
    />
  );
}

/** A label that is read by screen readers and Playwright but not shown (table cells). */
export function HiddenLabel({ for: id, children }: { for: string; children: preact.ComponentChildren }) {
  return (
    <label for={id} class="sr-only">
      {children}
    </label>
  );
}

/** The one row of a table that has nothing to list. */
export function EmptyRow({ columns, children }: { columns: number; children: preact.ComponentChildren }) {
  return (
    <tr>
      <td colSpan={columns} class="muted">
        {children}
      </td>
    </tr>
  );
}

/** A labelled select of `options` (values, or [value, label] pairs), e.g. a list filter. */
export function ChoiceField(props: {
  id: string;
  label: string;
  value: string;
  options: (string | [string, string])[];
  onChange: (value: string) => void;
}) {
  return (
    <div class="field">
      <label for={props.id}>{props.label}</label>
      <select id={props.id} value={props.value} onChange={(e) => props.onChange(e.currentTarget.value)}>
        {props.options.map((option) => {
          const [value, label] = typeof option === "string" ? [option, option] : option;
          return (
            <option value={value} key={value}>
              {label}
            </option>
          );
        })}
      </select>
    </div>
  );
}
