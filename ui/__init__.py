"""The operator's live dashboard (viser): reads station snapshots, sends operator intents."""
