"""The HTTP and websocket API (docs/api.md)."""
