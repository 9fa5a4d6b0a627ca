"""What determines a campaign's runs, for ``--resume`` to check: the resume identity.

A campaign resumed on other inputs would mix runs of two campaigns in one summary. The
identity holds a digest of every file a run reads and the versions of everything that runs it:

- the mission file and every file it includes, recursively (the loader's ``Mission.files``,
  ``nkauto:standard`` and the other shipped libraries among them);
- its side files: the heightmap (``TerrainModel.source``), the ground's DEM (``ground.dem``) and
  the ``.npy`` layers that DEM names, and any plugin option that names a regular file, relative
  to the mission's folder or absolute (such as ``stereo_pose: {calibration: calibration/demo.yaml}``);
- the fault file (``--faults``);
- nkauto's version and each loaded plugin's distribution and version (the plugin host's list);
- the options that change the runs: ``--seed`` and ``--runs``.

Files are named as the user knows them: relative to the mission's folder, ``nkauto:NAME`` for a
shipped file, else the absolute path. :func:`differences` says, one phrase each, what changed.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from nkauto import library as packaged


def digest(path: Path) -> str:
    """A short SHA-256 of a file's bytes, read in chunks ("missing" when it cannot be read)."""
    h = hashlib.sha256()
    try:
        with path.open("rb") as f:
            while chunk := f.read(1 << 20):
                h.update(chunk)
    except OSError:
        return "missing"
    return h.hexdigest()[:16]


def _label(path: Path, base: Path) -> str:
    path = path.resolve()
    if path.parent == packaged.DIRECTORY:
        return packaged.PREFIX + path.stem
    try:
        return path.relative_to(base).as_posix()
    except ValueError:
        return str(path)


def _dem_layers(dem_yaml: Path) -> list[Path]:
    """The ``.npy`` layers a DEM.yaml names (heights, soil, keepout), as its loader reads them."""
    from nkauto.files import read_checked
    from nkauto.terrain.dem import DEM_SPEC

    d = read_checked(dem_yaml, DEM_SPEC, "DEM file")
    return [dem_yaml.parent / d[k] for k in ("heights", "soil", "keepout") if d[k] is not None]


def _strings(value: Any) -> Iterator[str]:
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _strings(v)


def mission_files(mission: Any) -> list[Path]:
    """Every file the runs of ``mission`` read: itself, its includes and its side files."""
    base = mission.path.parent
    files = [Path(p) for p in mission.files]
    if mission.world.terrain.source is not None:
        files.append(Path(mission.world.terrain.source))
    if mission.ground_dem is not None:
        files += [Path(mission.ground_dem), *_dem_layers(Path(mission.ground_dem))]
    for text in _strings(mission.plugin_options):   # a plugin option that names a regular file
        if "\n" in text or "\0" in text or len(text) > 4096:
            continue
        candidate = base / text   # relative to the mission's folder, or absolute: anywhere
        try:
            if candidate.is_file():   # (not a FIFO or a device: reading one could hang)
                files.append(candidate)
        except (OSError, ValueError):
            continue
    out: list[Path] = []
    for f in files:
        if f.resolve() not in out:
            out.append(f.resolve())
    return out


def software(host: Any) -> dict[str, str]:
    """nkauto's version and each plugin's "distribution version" from the plugin ``host``'s list."""
    try:
        own = version("nkauto")
    except PackageNotFoundError:
        own = "unknown"
    return {"nkauto": own, **{f"plugin {k}": v for k, v in sorted(host.versions.items())}}


def identity(mission: Any, host: Any, faults: str | None, seed: int, runs: int) -> dict[str, Any]:
    """The resume identity of a campaign of ``runs`` runs of ``mission`` at ``seed`` with the
    plugins of ``host``."""
    base = mission.path.parent
    files = mission_files(mission) + ([Path(faults).resolve()] if faults else [])
    return {"inputs": {_label(f, base): digest(f) for f in files}, "software": software(host),
            "seed": seed, "runs": runs}


def differences(then: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """What differs between two identities, one phrase each (files first)."""
    out: list[str] = []
    a, b = then.get("inputs", {}), now.get("inputs", {})
    out += [f"{f} changed since the campaign started" for f in b if f in a and a[f] != b[f]]
    out += [f"{f} was not read when the campaign started" for f in b if f not in a]
    out += [f"{f} is no longer read" for f in a if f not in b]
    a, b = then.get("software", {}), now.get("software", {})
    out += [f"{n} was {a[n]}, is {b[n]} now" for n in b if n in a and a[n] != b[n]]
    out += [f"{n} ({b[n]}) was not installed when the campaign started" for n in b if n not in a]
    out += [f"{n} ({a[n]}) is no longer installed" for n in a if n not in b]
    out += [f"--{k} was {json.dumps(then[k])}, is {json.dumps(now[k])} now"
            for k in now if k not in ("inputs", "software") and then.get(k) != now[k]]
    return out
