"""The errors of the particle side, in a module of their own so that every module that raises
them (the scene loader, the particle generator, the contact laws, the wall kinds) imports them
without importing each other."""


class SceneError(ValueError):
    """Bad scene input. The message names the key (dotted path), the value and the allowed range."""
