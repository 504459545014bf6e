"""FMI 2.0 co-simulation units (FMUs) of the actuator model, the controller and the loop.

``export_plant_fmu(model, "plant.fmu")`` writes a source FMU with a binary for this
platform; see docs/fmu.md.
"""

from __future__ import annotations

__all__ = ["export_fmu", "export_plant_fmu"]


def export_plant_fmu(model, path, binary: bool = True, cc: str | None = None,
                     stop_time: float = 8.0, units=(None, None)) -> dict:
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
    from nnbc.export.fmu.build import build_fmu
    from nnbc.export.fmu.plant import plant_spec

    return build_fmu(plant_spec(model, stop_time=stop_time, units=units), path,
                     binary=binary, cc=cc)


def export_fmu(kind: str, model, path, scenario=None, compensator: str | None = None,
               identifier: str | None = None, binary: bool = True, cc: str | None = None,
               stop_time: float = 8.0, units=(None, None), seed: int = 0,
               fmi_version: str = "2.0", input_range_factor: float | None = None) -> dict:
    """Write the FMU of ``kind`` (``"plant"``, ``"controller"`` or ``"loop"``).

    Parameters
    ----------
    kind : str
    model : HWModel
        The plant model (for ``"plant"`` and ``"loop"``).
    path : str or Path
        The ``.fmu`` file.
    scenario : Scenario, optional
        Lead design and compensators, required for ``"controller"`` and ``"loop"`` (e.g.
        ``nnbc.scenario.spec.default()``).
    compensator : str, optional
        Name of the scenario's compensator (default ``"constant-bias"``).
    identifier : str, optional
        ``modelIdentifier`` (default ``nnbc_<kind>``).
    binary, cc, stop_time, units
        As :func:`export_plant_fmu`.
    seed : int
        Seed of a stochastic compensator's initial weights (as ``nnbc run``'s seed).
    fmi_version : {"2.0", "3.0"}
        FMI version (default 2.0).
    input_range_factor : float, optional
        Controller and loop: the physical range of the inputs as a multiple of the
        largest ``|ref|`` of the scenario (see
        :func:`nnbc.export.fmu.control.control_spec`).

    Returns
    -------
    dict
        Build information, plus ``variables`` (names in value-reference order) and, for
        the controller and the loop, ``compensator`` and ``seed`` (what went in).
    """
    from nnbc.export.fmu.build import build_fmu

    identifier = identifier or f"nnbc_{kind}"
    if kind == "plant":
        from nnbc.export.fmu.plant import plant_spec

        spec = plant_spec(model, identifier=identifier, stop_time=stop_time, units=units)
    elif kind in ("controller", "loop"):
        from nnbc.export.fmu.control import control_spec

        spec = control_spec(kind, model, scenario, compensator, identifier=identifier,
                            stop_time=stop_time, units=units, seed=seed,
                            input_range_factor=input_range_factor)
    else:
        from nnbc.errors import InputError

        raise InputError(f"unknown kind {kind!r} (plant, controller, loop)", key="kind")
    info = build_fmu(spec, path, binary=binary, cc=cc, fmi_version=fmi_version)
    info["variables"] = [v.name for v in spec.variables]
    if kind != "plant":
        from nnbc.export.fmu.control import DEFAULT_COMPENSATOR

        info["compensator"] = compensator or DEFAULT_COMPENSATOR
        info["seed"] = int(seed)
    return info
