"""Running: the one stepping loop (Episode, EpisodeBatch), simulate and simulate_batch, the
dm_env environment, the sweep."""
