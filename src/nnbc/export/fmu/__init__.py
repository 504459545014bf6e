"""FMI 2.0 co-simulation units (FMUs) of the actuator model, the controller and the loop.

``export_plant_fmu(model, "plant.fmu")`` writes a source FMU with a binary for this
platform; see docs/fmu.md.
"""

from __future__ import annotations

__all__ = ["export_plant_fmu"]


def export_plant_fmu(model, path, binary: bool = True, cc: str | None = None,
                     stop_time: float = 1.0, units=(None, None)) -> dict:
    """Write the plant FMU of ``model`` to ``path``.

    Parameters
    ----------
    model : HWModel
        The paper's model or one loaded from a model file (``nnbc.model.plant.load_model``).
    path : str or Path
        The ``.fmu`` file (written atomically).
    binary : bool
        Include the shared library for this platform (default); ``False``: sources only.
    cc : str, optional
        C compiler (default ``$CC`` or ``cc``).
    stop_time : float
        Default experiment stop time [s].
    units : (str or None, str or None)
        Units of the command ``u`` (and the edges ``a``, ``b``) and of the position ``y``.

    Returns
    -------
    dict
        Build information (``guid``, ``files``, ``binary``, ``cflags``).
    """
    from nnbc.export.fmu.fmi2 import build_fmu
    from nnbc.export.fmu.plant import plant_spec

    return build_fmu(plant_spec(model, stop_time=stop_time, units=units), path,
                     binary=binary, cc=cc)
