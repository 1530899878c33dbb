"""Known datasets (registry.toml, plus users' own files) and fetching them."""
