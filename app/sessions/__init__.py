"""Live teaching and playback sessions: their threads, states and events."""
