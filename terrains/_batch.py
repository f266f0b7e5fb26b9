"""Batches of terrains: one mujoco.batch.Batch over many grounds, and which
model fields differ between scenes."""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco
import mujoco.batch
import numpy as np

from ._base import Terrain, replace, reseed_model
from ._registry import get


def make_batch(
    build_model: Callable[[Terrain], mujoco.MjModel],
    configs: Sequence[Terrain | str],
    nthread: int = 0,
    **batch_kw,
) -> mujoco.batch.Batch:
    """One mujoco.batch.Batch, simulation i on terrain configs[i].

    build_model(terrain) -> MjModel builds each scene. Where the models differ
    only in per-simulation model fields (stiffness, damping, friction, masses),
    those fields are expanded on the first model; otherwise (other height
    fields, geometry) each simulation gets its own model via set_models, which
    needs the same sizes (same kind and grid; all rigid or all compliant).

    Grounds that differ only in the seed of a kind whose seed sets only its
    heights (`rough`) are built twice: the first, and one whose lowest and
    highest heights both differ from the first's where there is one, which
    must be the first's model with its height field (reseed_model) to the
    byte; the other seeds' models are then made that way, without
    compiling (without such a check, only those whose lowest and highest
    heights are the first's). A builder that uses the seed otherwise, or a
    scene whose statistic (centre, extent) follows the ground, fails that
    check and every ground is built.
    """
    terrains = [get(c) for c in configs]
    if not terrains:
        raise ValueError("configs = [] is out of range: must hold >= 1 terrain")
    # one build per distinct geometry and contact setting: the seed of an
    # unseeded kind (flat, steps, slope, ...) changes nothing
    keys = [repr(t if t.seeded else replace(t, seed=0)) for t in terrains]
    first: dict[str, Terrain] = {}
    for k, t in zip(keys, terrains, strict=True):
        first.setdefault(k, t)
    # the ground whose model each distinct ground's is made from: itself, or
    # the first of those that differ from it only in a heights-only seed
    lead: dict[str, str] = {}
    family: dict[str, str] = {}
    for k, t in first.items():
        f = repr(replace(t, seed=0)) if t.seed_sets_heights else k
        lead[k] = family.setdefault(f, k)
    workers = min(len(first), nthread or os.cpu_count() or 1)
    pool = ThreadPoolExecutor(workers) if workers > 1 else None
    try:
        rest = [k for k in first if lead[k] != k]
        both = sorted({*rest, *(lead[k] for k in rest)}, key=list(first).index)
        hs = _map(pool, lambda k: first[k].heights()[0], both)
        heights = dict(zip(both, hs, strict=True))
        ends = {k: (float(h.min()), float(h.max())) for k, h in heights.items()}

        def apart(k: str) -> bool:  # lowest and highest heights both differ
            a, b = ends[k], ends[lead[k]]
            return a[0] != b[0] and a[1] != b[1]

        check: dict[str, str] = {}  # a lead -> the other ground built to check
        for k in rest:
            if lead[k] not in check or (apart(k) and not apart(check[lead[k]])):
                check[lead[k]] = k
        # MuJoCo's compiler releases the GIL: the builds run side by side
        todo = [k for k in first if lead[k] == k] + list(check.values())
        made = _map(pool, build_model, [first[k] for k in todo])
        built = dict(zip(todo, made, strict=True))
        ok = {
            k: _same(reseed_model(built[k], first[c], heights[c]), built[c])
            for k, c in check.items()
        }

        def reseeded(k: str) -> mujoco.MjModel:
            m = None
            if ok[lead[k]] and (apart(check[lead[k]]) or ends[k] == ends[lead[k]]):
                m = reseed_model(built[lead[k]], first[k], heights.pop(k))
            return m if m is not None else build_model(first[k])

        todo = [k for k in rest if k not in built]
        built.update(zip(todo, _map(pool, reseeded, todo), strict=True))
    finally:
        if pool is not None:
            pool.shutdown()
    models = [built[k] for k in keys]
    base = models[0]
    batch = mujoco.batch.Batch(base, len(models), nthread, **batch_kw)
    diffs = differing_fields(models, within=mujoco.batch.MODEL_FIELDS)
    if diffs is not None:
        for name in sorted(diffs):
            arr = batch.expand(name)
            for i, m in enumerate(models):
                arr[i] = getattr(m, name)
    else:
        batch.set_models(models)
    return batch


def _same(a: mujoco.MjModel | None, b: mujoco.MjModel) -> bool:
    """Whether two models hold the same bytes (every array, the option,
    statistic and visual structs)."""
    if a is None or a.opt != b.opt or a.stat != b.stat or a.vis != b.vis:
        return False
    return all(
        getattr(a, n).tobytes() == getattr(b, n).tobytes() for n in _array_fields(a)
    )


def _map(pool: ThreadPoolExecutor | None, fn: Callable, items: list) -> list:
    return list(pool.map(fn, items) if pool is not None else map(fn, items))


def differing_fields(
    models: Sequence[mujoco.MjModel], within: Collection[str] | None = None
) -> set[str] | None:
    """Model array fields that differ between models; None if sizes differ
    or the option, statistic or visual structs do (those are not arrays),
    and with `within` as soon as a field outside it differs."""
    base = models[0]
    names = _array_fields(base)
    out: set[str] = set()
    for m in models[1:]:
        if m is base:
            continue
        # the structs compare field by field in C++ (no formatting)
        if m.opt != base.opt or m.stat != base.stat or m.vis != base.vis:
            return None
        for n in names:
            a, b = getattr(base, n), getattr(m, n)
            if a.shape != b.shape:
                return None
            if n in out or a.tobytes() == b.tobytes():  # same bits: equal
                continue
            if not np.array_equal(a, b, equal_nan=True):
                if within is not None and n not in within:
                    return None
                out.add(n)
    return out


def _array_fields(model: mujoco.MjModel) -> tuple[str, ...]:
    """The names of an MjModel's array fields (the same for every model)."""
    global _ARRAY_FIELDS
    if _ARRAY_FIELDS is None:
        _ARRAY_FIELDS = tuple(
            n
            for n in dir(model)
            if not n.startswith("_") and isinstance(getattr(model, n, None), np.ndarray)
        )
    return _ARRAY_FIELDS


_ARRAY_FIELDS: tuple[str, ...] | None = None


__all__ = ["differing_fields", "make_batch"]
