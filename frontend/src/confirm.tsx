// A button that asks before it acts: the first click shows the question with a confirm and a
// keep button in place (no window.confirm, so keyboard and browser tests drive it the same way).
// Escape (or "Keep") closes the question and gives the focus back to the button.

import { useEffect, useRef, useState } from "preact/hooks";
import { t } from "./i18n.ts";

export function ConfirmButton(props: {
  label: string;
  ariaLabel?: string;
  question: string;
  confirmLabel: string;
  keepLabel?: string;
  onConfirm: () => void;
}) {
  const [asking, setAsking] = useState(false);
  const confirmRef = useRef<HTMLButtonElement>(null);
  const openRef = useRef<HTMLButtonElement>(null);
  const wasAsking = useRef(false);
  useEffect(() => {
    if (asking) confirmRef.current?.focus();
    else if (wasAsking.current) openRef.current?.focus();
    wasAsking.current = asking;
  }, [asking]);
  if (!asking)
    return (
      <button type="button" class="danger small" ref={openRef} aria-label={props.ariaLabel} onClick={() => setAsking(true)}>
        {props.label}
      </button>
    );
  return (
    <span
      class="confirm"
      role="group"
      aria-label={props.question}
      data-testid="confirm"
      onKeyDown={(e) => {
        if (e.key !== "Escape") return;
        e.preventDefault(); // handled: an open panel behind the question stays open
        setAsking(false);
      }}
    >
      <span class="confirm-q">{props.question}</span>
      <button
        type="button"
        class="danger small"
        ref={confirmRef}
        onClick={() => {
          setAsking(false);
          props.onConfirm();
        }}
      >
        {props.confirmLabel}
      </button>
      <button type="button" class="secondary small" onClick={() => setAsking(false)}>
        {props.keepLabel ?? t("Keep")}
      </button>
    </span>
  );
}
