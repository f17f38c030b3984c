"""The 3D view: the viser scene (the only viser user) and its same-origin websocket proxy."""
