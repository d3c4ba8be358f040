"""MuJoCo helpers shared by every embodiment and task: scene composition, actuation, cameras."""
