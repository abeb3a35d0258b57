// A button that asks before it acts: the first click shows the question with a confirm and a
// keep button in place (no window.confirm, so keyboard and browser tests drive it the same way).

import { useEffect, useRef, useState } from "preact/hooks";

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
  useEffect(() => {
    if (asking) confirmRef.current?.focus();
  }, [asking]);
  if (!asking)
    return (
      <button type="button" class="danger small" aria-label={props.ariaLabel} onClick={() => setAsking(true)}>
        {props.label}
      </button>
    );
  return (
    <span class="confirm" role="group" aria-label={props.question} data-testid="confirm">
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
        {props.keepLabel ?? "Keep"}
      </button>
    </span>
  );
}
