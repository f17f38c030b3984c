"""Parts the app teaches on: the built-in catalogue and uploaded meshes, and geometry derived from them."""
