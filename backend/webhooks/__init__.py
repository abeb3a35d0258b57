"""Webhooks to LIMS and other lab software (Standard Webhooks signing, an outbox, a sender).

`outbox.Outbox` turns a job's steps into outbox rows on the fleet hub (recorded in the same
batch as the job's change); `sender.WebhookSender` delivers them from its own task, in order
per job, with retries; `signing` and `urls` are the rules for signatures and receivers.
"""
