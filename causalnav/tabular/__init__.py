"""The tabular contextual MDP: arenas from ASCII maps, the model as arrays, the demonstrator and its data."""
