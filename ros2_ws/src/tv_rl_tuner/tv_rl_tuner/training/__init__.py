"""Training loops (online, offline from recordings), evaluation returns and run artefacts."""
