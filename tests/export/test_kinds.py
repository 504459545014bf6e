"""The export entries of the kernel kinds (:mod:`nnbc.export.kinds`): every registered
compensator is exportable or says why not, and each entry's regions tile the arrays its
compensator packs, so no slot of a parameter or state array is missing from the C."""

import numpy as np
import pytest

from nnbc.compensators import COMPENSATORS, Context, make_compensator
from nnbc.export.kinds import KINDS, fields, record_docs
from nnbc.kernels import records as kr
from nnbc.scenario.spec import default


def _packed(name):
    scn = default()
    comp = scn.compensators.get(name) or make_compensator(name)
    ctx = Context(plant=scn.plant, lead=scn.lead, ts=scn.plant.ts)
    p, s = comp.pack(ctx, np.random.default_rng(0))
    return comp, np.asarray(p), np.asarray(s)


@pytest.mark.parametrize("name", list(COMPENSATORS))
def test_every_compensator_is_exportable_or_says_why(name):
    comp = make_compensator(name)
    assert (comp.kind in KINDS) != bool(comp.not_exportable), (name, comp.not_exportable)


@pytest.mark.parametrize("name", [n for n in COMPENSATORS
                                  if make_compensator(n).kind in KINDS])
def test_regions_cover_each_packed_array_once(name):
    """The regions of ``p`` and ``s`` cover every slot of the packed arrays exactly once
    (work regions included), whatever the kind's layout."""
    comp, p, s = _packed(name)
    entry = KINDS[comp.kind]
    for regions, arr in ((entry.params(p), p), (entry.state(p, s), s)):
        hit = np.zeros(len(arr), dtype=int)
        if arr is p and entry.settings is not None:
            # the NN kinds' header is the settings record, read as its named fields
            rec = entry.settings(p)
            assert list(p[:len(rec)]) == [float(v) for v in rec]
            hit[:len(rec)] = 1
        for r in regions:
            assert 0 <= r.start and r.start + r.size <= len(arr), (name, r)
            hit[r.start:r.start + r.size] += 1
        if regions:
            assert (hit == 1).all(), (name, np.nonzero(hit != 1)[0])


def test_fields_follow_the_record_and_its_comments():
    regs = fields(kr.NullState, "s")
    assert [r.name for r in regs] == list(kr.NullState._fields)
    assert [r.start for r in regs] == list(range(len(kr.NullState._fields)))
    docs = record_docs(kr.NullState)
    assert docs["integ"].startswith("the integral I")
    assert regs[0].what.startswith(docs["integ"]) and "s[NullState.integ]" in regs[0].what
