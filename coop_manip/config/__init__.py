"""Configuration: scenarios (TOML + --set) validated into a frozen Scenario; the schema is
declared once."""
