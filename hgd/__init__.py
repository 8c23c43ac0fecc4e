"""hgd: HG-DAgger, behavioural cloning and DAgger on the paper's weaving task.

Importing hgd registers the gymnasium id `hgd/Weave-v0`: at once where gymnasium is loaded, else the
moment gymnasium's own import completes, so that a process that never builds an env (most pipeline
stages) does not pay for importing gymnasium.
"""

import sys

ENV_ID = "hgd/Weave-v0"


def _register(gym) -> None:
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="hgd.world.env:WeaveEnv")


class _RegisterOnImport:
    """A meta-path finder for gymnasium alone: the spec the other finders give, whose module, once run,
    registers ENV_ID (and retires this finder)."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        for finder in sys.meta_path:
            spec = None if finder is self or not hasattr(finder, "find_spec") else finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        load = getattr(spec.loader, "exec_module", None)
        if load is not None:
            def exec_module(module) -> None:
                load(module)
                _register(module)
                if self in sys.meta_path:
                    sys.meta_path.remove(self)

            spec.loader.exec_module = exec_module
        return spec


if "gymnasium" in sys.modules:
    _register(sys.modules["gymnasium"])
elif not any(isinstance(f, _RegisterOnImport) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnImport())

__all__ = ["ENV_ID"]
