"""Python controller scripts with the paper's API (section 5, appendix A). See docs/scripting.md.

- :class:`ScriptHost` runs controller classes (start() once, step() every tick) in the `scripts` node or
  in-process with the Harness;
- :mod:`gambol.scripting.api` is what scripts see: ``skeleton``, ``getPosition``, ``isColliding``, ...;
- :mod:`gambol.scripting.helpers` are expert helpers animators call (orient while falling, reach, crouch,
  keep the COM over the feet).
"""

from .api import ScriptAPIError, ScriptContext, Skeleton, build_namespace, function_names, twin_pairs
from .host import ControllerSpec, ScriptHost, controllers_dir, resolve_script
from .loader import ScriptError, load_script
from .mirror import ModelMirror

__all__ = ["ScriptHost", "ControllerSpec", "ModelMirror", "Skeleton", "ScriptContext", "ScriptError",
           "ScriptAPIError", "build_namespace", "function_names", "twin_pairs", "load_script", "controllers_dir",
           "resolve_script", "make_host"]


def make_host(scene: str = "flat", character: str = "humanoid", controllers: list | tuple = (),
              **options) -> ScriptHost:
    """A host for in-process use (Harness): controllers are ControllerSpec or (file, class) pairs."""
    specs = [c if isinstance(c, ControllerSpec) else ControllerSpec(resolve_script(c[0], [controllers_dir()]), c[1])
             for c in controllers]
    world_kwargs = options.pop("world", None)
    return ScriptHost(ModelMirror(scene, character, world_kwargs), specs, **options)
