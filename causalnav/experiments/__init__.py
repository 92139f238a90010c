"""The jobs behind the subcommands (one module each) and what they share: trial runner, scoring, plots, recordings."""
