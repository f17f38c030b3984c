"""Pure simulation of the Contour Teach smart tool on a MuJoCo Cobra SCARA (no web, no threads)."""
