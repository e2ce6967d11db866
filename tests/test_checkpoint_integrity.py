"""A checkpoint that disagrees with itself is refused: a field damaged or edited (θ, the
history, the counters, a dtype, a method's state, a key removed or added, a truncated run)
raises ``FileFormatError`` naming the file and the field when the run resumes, for
``optimize`` (PIBB, CMAES, GradientDescent with a line search) and ``run_online``
(RecedingHorizon, JumpSignRule); an intact checkpoint resumes bit for bit.

The checkpoint is sealed by a SHA-256 checksum in its ``meta``; :func:`_reseal` recomputes
it (the documented layout) to show that a forger who does so is still refused by the
consistency checks of the fields against each other."""

from __future__ import annotations

import hashlib
import json
import re

import numpy as np
import pytest

from fepg.gradients import LikelihoodRatio
from fepg.sde.files import FileFormatError, read_npz, write_npz
from fepg.tasks import arm_tracking, jump_task, via_point_task
from fepg.train import (
    CMAES,
    PIBB,
    GradientDescent,
    JumpSignRule,
    LineSearch,
    RecedingHorizon,
    optimize,
    run_online,
)

VIA = via_point_task(exploration=5.0)
ARM = arm_tracking()
JUMP = jump_task(n_train=100, seed=1)


def pibb():
    return PIBB(np.zeros(VIA.n_params), 5.0, seed=1)


def cmaes():
    return CMAES(np.zeros(VIA.n_params), 5.0, seed=1)


def line_search():
    return GradientDescent(LikelihoodRatio(), np.zeros(VIA.n_params), n_rollouts=4,
                           step=LineSearch(50.0))  # fmt: skip


def run_optimize(make, budget, path=None):
    return optimize(make(), VIA, max_rollouts=budget, seed=7, monitor=False, checkpoint=path)


def run_arm(n_steps, path=None):
    learner = RecedingHorizon(ARM.signed_derivative(), step_size=0.4)
    return run_online(learner, ARM, ARM.theta0, n_steps=n_steps, seed=3, checkpoint=path,
                      checkpoint_every=20)  # fmt: skip


def run_jump(n_steps, path=None):
    return run_online(JumpSignRule(step_size=0.002), JUMP, JUMP.theta0, n_steps=n_steps, seed=5,
                      checkpoint=path, checkpoint_every=20)  # fmt: skip


# each loop: (write the checkpoint, resume it)
LOOPS = {
    "pibb": (lambda p: run_optimize(pibb, 40, p), lambda p: run_optimize(pibb, 80, p)),
    "cmaes": (lambda p: run_optimize(cmaes, 40, p), lambda p: run_optimize(cmaes, 80, p)),
    "line-search": (
        lambda p: run_optimize(line_search, 20, p),
        lambda p: run_optimize(line_search, 40, p),
    ),
    "arm": (lambda p: run_arm(60, p), lambda p: run_arm(80, p)),
    "jump": (lambda p: run_jump(60, p), lambda p: run_jump(100, p)),
}
OPTIMIZE = ("pibb", "cmaes", "line-search")


def load(path):
    data = read_npz(path, kind="checkpoint")
    return data, json.loads(str(data.pop("meta")))


def save(path, arrays, meta):
    """The file as an editor with numpy writes it back: the old checksum kept."""
    write_npz(path, {"meta": np.array(json.dumps(meta)), **arrays}, kind="checkpoint")


def _reseal(path, arrays, meta):
    """Write with a checksum recomputed for the edited contents (the documented layout)."""
    rest = {k: v for k, v in meta.items() if k != "checksum"}
    digests = {}
    for k in sorted(arrays):
        h = hashlib.sha256(json.dumps([k, arrays[k].dtype.str, list(arrays[k].shape)]).encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
        digests[k] = h.hexdigest()
    whole = hashlib.sha256()
    for k, d in digests.items():
        whole.update(f"array {k} {d}\n".encode())
    whole.update(json.dumps(rest, sort_keys=True).encode())
    per_meta = {
        k: hashlib.sha256(json.dumps([k, rest[k]], sort_keys=True).encode()).hexdigest()
        for k in sorted(rest)
    }
    checksum = {"arrays": digests, "meta": per_meta, "sha256": whole.hexdigest()}
    save(path, arrays, {**rest, "checksum": checksum})


def refused(loop, path, field):
    with pytest.raises(FileFormatError) as info:
        LOOPS[loop][1](path)
    message = str(info.value)
    assert str(path) in message, message
    assert re.search(field, message), message


# -- edits that still parse: refused by the checksum -------------------------------------------


def _nudge(a, index=-1):
    a = a.copy()
    a.reshape(-1)[index] += 0.5
    return a


def _theta(arrays, meta):
    arrays["thetas"] = _nudge(arrays["thetas"])
    return r"thetas"


def _history_value(arrays, meta):
    arrays["history/seconds"] = arrays["history/seconds"] * 0.5
    return r"history/seconds"


def _count(arrays, meta):
    counters = meta["counters"]
    counters["used" if "used" in counters else "steps"] += 1
    return r"meta\.counters"


def _dtype(arrays, meta):
    arrays["thetas"] = arrays["thetas"].astype(np.float32)
    return r"thetas"


def _state(arrays, meta):
    name = next(k for k in sorted(arrays) if k.startswith("state/") and arrays[k].size)
    arrays[name] = _nudge(arrays[name], 0)
    return re.escape(name)


def _removed(arrays, meta):
    last = meta["history"].pop()
    del arrays[f"history/{last}"]
    return r"history/|meta\.history"


def _added(arrays, meta):
    arrays["history/extra"] = np.zeros(arrays["history/seconds"].shape)
    return r"history/extra"


def _truncated(arrays, meta):  # the whole history one record shorter
    for k in [k for k in arrays if k.startswith("history/")]:
        arrays[k] = arrays[k][:-1]
    return r"history/"


EDITS = {
    "theta": _theta,
    "history-value": _history_value,
    "count": _count,
    "dtype": _dtype,
    "state": _state,
    "removed-key": _removed,
    "added-key": _added,
    "truncated": _truncated,
}


@pytest.mark.parametrize("edit", EDITS)
@pytest.mark.parametrize("loop", LOOPS)
def test_an_edited_checkpoint_is_refused_naming_the_file_and_the_field(tmp_path, loop, edit):
    path = tmp_path / "ck.npz"
    LOOPS[loop][0](path)
    arrays, meta = load(path)
    field = EDITS[edit](arrays, meta)
    save(path, arrays, meta)
    refused(loop, path, rf"damaged: its checksum does not match \(field ({field})")


# -- resealed forgeries: refused by the consistency of the fields ------------------------------


def _optimize_used(arrays, meta):
    meta["counters"]["used"] += 4
    return r"counters\['used'\]"


def _online_steps(arrays, meta):
    meta["counters"]["steps"] = int(arrays["history/steps"][-1]) - 1
    return r"counters\['steps'\]"


def _float_count(arrays, meta):
    counters = meta["counters"]
    key = "used" if "used" in counters else "steps"
    counters[key] = counters[key] + 0.5
    return rf"counters\['{key}'\]"


def _seconds_back(arrays, meta):
    seconds = arrays["history/seconds"].copy()
    seconds[-1] = seconds[0] - 1.0
    arrays["history/seconds"] = seconds
    return r"history/seconds"


def _seconds_nan(arrays, meta):
    arrays["history/seconds"] = _nudge(arrays["history/seconds"]) * np.nan
    return r"history/seconds"


def _steps_back(arrays, meta):
    steps = arrays["history/steps"].copy()
    steps[1] = steps[0] - 1
    arrays["history/steps"] = steps
    return r"history/steps"


def _rollouts_fraction(arrays, meta):
    arrays["history/rollouts"] = arrays["history/rollouts"] + 0.25
    return r"history/rollouts"


def _int_thetas(arrays, meta):
    arrays["thetas"] = np.round(arrays["thetas"]).astype(np.int64)
    return r"thetas"


def _int_history(arrays, meta):
    arrays["history/rollouts"] = arrays["history/rollouts"].astype(np.int64)
    return r"history/rollouts"


def _float32_history(arrays, meta):
    arrays["history/cost"] = arrays["history/cost"].astype(np.float32)
    return r"history/cost"


def _unlisted_column(arrays, meta):
    arrays["history/extra"] = np.zeros(arrays["history/seconds"].shape)
    return r"history/extra"


def _unknown_key(arrays, meta):
    meta["counters"]["keys"] = [*meta["counters"]["keys"], "zzz"]
    return r"counters\['keys'\]"


FORGERIES = [
    ("pibb", _optimize_used),
    ("line-search", _optimize_used),
    ("arm", _online_steps),
    ("jump", _online_steps),
    ("cmaes", _float_count),
    ("jump", _float_count),
    ("pibb", _seconds_back),
    ("arm", _seconds_nan),
    ("jump", _steps_back),
    ("cmaes", _rollouts_fraction),
    ("line-search", _float32_history),
    ("pibb", _int_thetas),
    ("pibb", _int_history),
    ("jump", _int_history),
    ("cmaes", _unlisted_column),
    ("arm", _unlisted_column),
    ("line-search", _unknown_key),
]


@pytest.mark.parametrize(
    ("loop", "forge"), FORGERIES, ids=[f"{loop}-{f.__name__[1:]}" for loop, f in FORGERIES]
)
def test_a_resealed_inconsistent_checkpoint_is_refused(tmp_path, loop, forge):
    path = tmp_path / "ck.npz"
    LOOPS[loop][0](path)
    arrays, meta = load(path)
    _reseal(tmp_path / "same.npz", dict(arrays), meta)  # resealed unchanged: it resumes
    LOOPS[loop][1](tmp_path / "same.npz")
    field = forge(arrays, meta)
    _reseal(path, arrays, meta)
    refused(loop, path, rf"checkpoint .*ck\.npz is damaged: .*{field}")


def test_a_checkpoint_without_its_checksum_is_refused(tmp_path):
    path = tmp_path / "ck.npz"
    LOOPS["pibb"][0](path)
    arrays, meta = load(path)
    del meta["checksum"]
    save(path, arrays, meta)
    refused("pibb", path, r"no checksum \(field meta\.checksum is missing")


# -- an intact checkpoint resumes bit for bit --------------------------------------------------


def _same(a, b):
    np.testing.assert_array_equal(a.thetas, b.thetas)
    assert a.history.keys() == b.history.keys()
    for key in a.history:
        if key != "seconds":
            np.testing.assert_array_equal(a.history[key], b.history[key], err_msg=key)


@pytest.mark.parametrize("loop", LOOPS)
def test_an_intact_checkpoint_resumes_bit_for_bit(tmp_path, loop):
    write, resume = LOOPS[loop]
    whole = resume(None)
    path = tmp_path / "ck.npz"
    write(path)
    arrays, meta = load(path)
    assert set(meta["checksum"]) == {"arrays", "meta", "sha256"}
    assert sorted(meta["checksum"]["arrays"]) == sorted(arrays)
    save(path, arrays, meta)  # read and written back unchanged: still whole
    _same(resume(path), whole)
