"""ctrl-exp's Hydra launcher (``hydra/launcher=cores``, the default): see cores_launcher.py."""
