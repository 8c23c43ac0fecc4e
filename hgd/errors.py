"""Errors hgd raises on bad input. Each message names the field, array or file at fault."""


class HgdError(ValueError):
    """Base class: bad input that hgd refuses before doing any work."""


class ConfigError(HgdError):
    """An invalid setting, e.g. a non-positive lane width or an unknown method name."""


class ActionError(HgdError):
    """An action that is not (steering, speed command) as two finite real numbers (a bool, a
    string, NaN, the wrong shape)."""


class EpisodeError(HgdError):
    """A call the episode is not in a state for: step before the first reset, or after the
    episode ended (terminated or truncated) and before the next reset."""


class DataError(HgdError):
    """An empty, mismatched, non-finite or corrupt dataset."""


class CheckpointError(HgdError):
    """A corrupt, incompatible or mismatched novice checkpoint."""


class StorageError(HgdError):
    """A file the operating system will not let hgd write (no permission, a full disk, a file
    where a folder should be): names the path."""
