"""The wire between a controller and its prediction child (:mod:`rtctl.offload`): a request's
and a reply's bytes, the shared-memory mailbox that carries them, and the check a reply must
pass before anything of it takes effect.

A request (:meth:`_Mailbox.put_flat`) is ``float64`` values, row-major: the history's
positions ``(H, 3)`` [m], its input frames ``(H, C)`` (none for a model without the input),
the goals ``(G, 3)`` [m], in its slot behind ``int64 [seq, H, C, G, crc]``.

A reply (:func:`pack_reply`; in its slot behind ``int64 [seq, length, crc]``) is two parts.
The fast part, what taking effect sets (the child computed it:
:func:`rtctl.fine.effect_values`), so that the control thread unpacks a handful of arrays
(:func:`unpack_fast`): the header :data:`_FAST` (``int64 [n, G, G', prediction dtype code,
covariance dtype code, full part's offset in bytes]``, ``G'`` -1 without a learned posterior),
then ``probs (G,)`` f64, ``learned (G',)`` f64, the prediction ``(n, 3)`` [m] and its
covariances ``(n, 3, 3)`` [m^2] in their own dtypes, zero bytes to a multiple of 8. The full
part, the whole :class:`rtctl.fine.PredictionResult` as one ``float64`` vector (:func:`_pack`;
:func:`unpack` its inverse, bit for bit and dtype for dtype): a 16-float header (``G, S, D, G',
none, fallback``, then the ten arrays' dtype codes, 0 for an absent one), then the goal map's
arrays in :data:`_EST`'s order (``(G,)``, ``(G,)``, ``(S,)``, ``(S, 2)``, ``(S, 2, 2)``,
``(S,)``, ``(S,)``), the most likely mode ``(D, 3)`` [m] and its covariances ``(D, 3, 3)``
[m^2], and a goal-aware model's posterior ``(1, G')``. A dtype code is an index into
:data:`_DTYPES` (float64, float32, bool, int64: float64 holds every value of each exactly);
``S`` is the decoded modes, ``D`` the model's decoded points.

A reply is taken only when its mailbox slot's CRC matches (a slot caught mid-write) *and* its
content can be the reply to the request (:func:`check_reply`): every size what the request and
the model ask for (:class:`ReplySpec`: ``G`` goals, 1 to ``decode_steps`` points, the decoded
modes, a goal-aware model's posterior), the dtype codes those of floats (a boolean
``crossed``), the offsets and the length exactly what the sizes give, the probabilities, the
prediction and its covariances finite, the probabilities in [0, 1] and (``method="analytic"``)
summing to 1, the goal map's probabilities the fast part's. A refusal's reason is one of
:data:`REFUSALS`.
"""

from __future__ import annotations

import math
import os
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from rtctl.errors import ConfigError
from rtctl.fine import PredictionResult, effect_values
from rtctl.goals import GoalEstimate

#: :class:`rtctl.goals.GoalEstimate`'s array fields in :func:`_pack`'s order (``none`` is a
#: float, ``fallback`` a bool)
_EST = ("probs", "raw", "crossed", "crossing_mean", "crossing_cov", "crossing_time", "weights")
#: the dtypes a packed array may have (float64 holds every value of each exactly)
_DTYPES = (np.dtype(np.float64), np.dtype(np.float32), np.dtype(np.bool_), np.dtype(np.int64))
_F64 = _DTYPES[0]


def _pack(res: PredictionResult) -> np.ndarray:
    """A :class:`PredictionResult` as one ``float64`` vector: ``[G, S, D, G', none, fallback]``,
    each array's dtype code (:data:`_DTYPES`), then the arrays' values."""
    e, gp = res.estimate, res.goal_probs
    arrays = [np.asarray(getattr(e, k)) for k in _EST] + [res.most_likely, res.most_likely_cov]
    arrays += [] if gp is None else [np.asarray(gp)]
    g, s_, d = len(e.probs), len(e.crossed), len(res.most_likely)
    head = [g, s_, d, -1 if gp is None else gp.shape[1], e.none, float(e.fallback)]
    head += [_DTYPES.index(a.dtype) for a in arrays] + [0] * (10 - len(arrays))
    return np.concatenate([np.asarray(head, np.float64)] + [a.ravel() for a in arrays])


def unpack(v: np.ndarray) -> PredictionResult:
    """:func:`_pack`'s inverse, bit for bit and dtype for dtype (its arrays are views of
    ``v`` where float64)."""
    head = v[:16].tolist()  # one call, not sixteen numpy scalars
    key = (*head[:4], *head[6:16])
    plan = _PLANS.get(key)
    if plan is None:
        plan = _PLANS[key] = _plan(key)
    out = [
        v[a:b].reshape(shape) if dt is None else v[a:b].astype(dt).reshape(shape)
        for a, b, shape, dt in plan
    ]
    est = GoalEstimate(out[0], out[1], head[4], bool(head[5]), *out[2:7])
    return PredictionResult(est, out[9] if len(out) > 9 else None, out[7], out[8])


#: :func:`unpack`'s slicing plans, by header (sizes and dtype codes): a handful per controller
_PLANS: dict[tuple, list] = {}


def _plan(key: tuple) -> list[tuple[int, int, tuple[int, ...], np.dtype | None]]:
    g, s_, d, gq = (int(x) for x in key[:4])
    shapes = [(g,), (g,), (s_,), (s_, 2), (s_, 2, 2), (s_,), (s_,), (d, 3), (d, 3, 3)]
    shapes += [] if gq < 0 else [(1, gq)]
    i, plan = 16, []
    for j, shape in enumerate(shapes):
        n = math.prod(shape)
        code = int(key[4 + j])
        plan.append((i, i + n, shape, _DTYPES[code] if code else None))
        i += n
    if len(_PLANS) > 64:  # goal counts change rarely; never grow without bound
        _PLANS.clear()
    return plan


#: A reply's fast part, ahead of the full result (:func:`_pack`): what taking effect sets, so
#: the control thread unpacks a handful of arrays (:func:`unpack_fast`) and the goal map's
#: other fields only when read: ``n`` (prediction points), ``G``, ``G'`` (-1: no learned
#: posterior), the prediction's and its covariances' dtype codes (:data:`_DTYPES`), and the
#: full part's offset [bytes]; then ``probs (G,)`` f64, ``learned (G',)`` f64, the prediction
#: ``(n, 3)`` and its covariances ``(n, 3, 3)`` in their own dtypes.
_FAST = struct.Struct("<qqqqqq")


def pack_reply(res: PredictionResult, n_goals: int, plane_height: float) -> bytes:
    """A reply's bytes: the fast part (:data:`_FAST`), then :func:`_pack`'s full result."""
    learned, pred, cov, n = effect_values(
        res.goal_probs, res.most_likely, res.most_likely_cov, n_goals, plane_height
    )
    probs = np.asarray(res.estimate.probs, np.float64)
    body = probs.tobytes() + (b"" if learned is None else learned.tobytes())
    body += pred.tobytes() + cov.tobytes()
    pad = -(_FAST.size + len(body)) % 8
    off = _FAST.size + len(body) + pad
    head = _FAST.pack(
        n, len(probs), -1 if learned is None else len(learned),
        _DTYPES.index(pred.dtype), _DTYPES.index(cov.dtype), off,
    )  # fmt: skip
    return head + body + bytes(pad) + _pack(res).tobytes()


def unpack_fast(data: bytearray) -> tuple:
    """A reply's fast part: ``(probs, learned, prediction, prediction_cov, n, full)``, views of
    ``data`` (``full``: the full result's bytes, for :func:`unpack`)."""
    n, g, gl, pc, cc, off = _FAST.unpack_from(data)
    i = _FAST.size
    probs = np.frombuffer(data, np.float64, g, i)
    i += 8 * g
    learned = None
    if gl >= 0:
        learned = np.frombuffer(data, np.float64, gl, i)
        i += 8 * gl
    pdt, cdt = _DTYPES[pc], _DTYPES[cc]
    pred = np.frombuffer(data, pdt, 3 * n, i).reshape(n, 3)
    cov = np.frombuffer(data, cdt, 9 * n, i + pdt.itemsize * 3 * n).reshape(n, 3, 3)
    return probs, learned, pred, cov, n, memoryview(data)[off:]


def unpack_reply(data: bytearray) -> PredictionResult:
    """A reply's full result (:func:`pack_reply`'s second part)."""
    return unpack(np.frombuffer(data, np.float64, offset=_FAST.unpack_from(data)[5]))


#: why a reply was refused (:func:`check_reply`; the keys of
#: :attr:`rtctl.offload.PredictionWorker.refused`):
#: not the awaited request's, a size not what the request or the model asks for, a dtype code
#: that is not the field's, offsets or a length that disagree with the sizes, a non-finite
#: value, a value out of its range, the goal map's probabilities not the fast part's
REFUSALS = ("ticket", "count", "dtype", "layout", "nonfinite", "range", "mismatch")
#: :func:`_pack`'s dtype codes (:data:`_DTYPES`) a genuine result's fields may have: floats,
#: and ``crossed`` a bool (``probs, raw, crossed, crossing_mean, crossing_cov, crossing_time,
#: weights, most_likely, most_likely_cov, goal_probs``)
_FLOATS = (0, 1)
_EST_CODES = frozenset(
    (a, b, 2, c, d, e, f) for a in _FLOATS for b in _FLOATS for c in _FLOATS for d in _FLOATS
    for e in _FLOATS for f in _FLOATS
)  # fmt: skip


@dataclass(frozen=True)
class ReplySpec:
    """What every reply to this worker's requests is, whatever the request (the model's facts
    and the configuration; the request gives the goal count).

    Attributes:
        decode_steps: the model's decoded points (``most_likely``'s rows; the fast part's
            ``n`` is 1 to this many).
        modes: the decoded modes ``S`` (``goal_modes="ml"``: 1; ``"all"``: the model's ``K``).
        goal_input: a goal-aware model (the reply holds its posterior; none otherwise).
        normalised: the goal map's probabilities sum to 1 (``method="analytic"``; the grid's
            are scores, non-negative).
    """

    decode_steps: int
    modes: int
    goal_input: bool
    normalised: bool


def check_reply(data: bytes | bytearray, spec: ReplySpec, goals: int) -> tuple[str, str] | None:
    """Why ``data`` cannot be the reply (:func:`pack_reply`) to a request over ``goals`` goals:
    ``(reason, what)``, ``reason`` one of :data:`REFUSALS`, ``what`` naming the field, its value
    and what was expected; None where it can. Reads ``data`` through views only (what a reply's
    header claims is never allocated)."""
    size = len(data)
    if size < _FAST.size:
        return "layout", f"{size} bytes; expected at least {_FAST.size}"
    n, g, gl, pc, cc, off = _FAST.unpack_from(data)
    if g != goals:
        return "count", f"probs has {g} goals; expected {goals}, the request's"
    if not 1 <= n <= spec.decode_steps:
        return "count", f"{n} prediction points; expected 1 to {spec.decode_steps}"
    if spec.goal_input != (gl >= 0) or gl > goals:
        want = f"0 to {goals}" if spec.goal_input else "-1 (a model without goal inputs)"
        return "count", f"a learned posterior of {gl} goals; expected {want}"
    if pc not in _FLOATS or cc not in _FLOATS:
        return "dtype", f"prediction dtype codes ({pc}, {cc}); expected float codes {_FLOATS}"
    pdt, cdt = _DTYPES[pc], _DTYPES[cc]
    body = 8 * (g + max(gl, 0)) + (pdt.itemsize * 3 + cdt.itemsize * 9) * n
    full = _FAST.size + body + (-(_FAST.size + body) % 8)
    if off != full or size < full + 128 or (size - full) % 8:
        return "layout", f"full part at byte {off} of {size}; expected at {full}, 16 floats or more"
    head = np.frombuffer(data, np.float64, 16, off).tolist()
    s_, d, gq = spec.modes, spec.decode_steps, head[3]
    ok_gq = (
        gq == -1 if gl < 0 else 1 <= gq <= _Mailbox.REP_BYTES and gq == int(gq) and gl == min(gq, g)
    )
    if head[:3] != [goals, s_, d] or not ok_gq:
        return "count", (
            f"goal map sizes (G, S, D, G')={tuple(head[:4])}; expected ({goals}, {s_}, {d}, "
            f"{'-1' if gl < 0 else f'>= {max(gl, 1)}'})"
        )
    codes = head[6:16]
    if (
        tuple(codes[:7]) not in _EST_CODES
        or codes[7:9] != [pc, cc]
        or codes[9] not in (_FLOATS if gl >= 0 else (0,))
    ):
        return "dtype", (
            f"goal map dtype codes {codes}; expected float codes {_FLOATS}, crossed's 2, the "
            f"prediction's ({pc}, {cc}), {'a float code' if gl >= 0 else '0'} last"
        )
    lengths = [g, g, s_, 2 * s_, 4 * s_, s_, s_, 3 * d, 9 * d] + ([int(gq)] if gl >= 0 else [])
    if size - off != 8 * (16 + sum(lengths)):
        return "layout", (
            f"goal map of {(size - off) // 8} floats; expected {16 + sum(lengths)} by its sizes"
        )
    none, fallback = head[4], head[5]
    if fallback not in (0.0, 1.0) or not (none != none or 0.0 <= none <= 1.0):
        return "range", f"goal map none={none}, fallback={fallback}; expected NaN or [0, 1], 0 or 1"
    # finite: each array's squares' sum (NaN or inf where any value is; values beyond ~1e19
    # in float32, ~1e154 in float64, which no genuine reply holds, are refused too): one BLAS
    # call each, ~0.5 us
    f64 = np.frombuffer(data, np.float64, g + max(gl, 0), _FAST.size)
    i = _FAST.size + 8 * len(f64)
    v = np.frombuffer(data, np.float64, offset=off)
    at_mean, at_weights = 16 + 2 * g + s_, 16 + 2 * g + 8 * s_
    for name, a in (
        ("probs or learned posterior", f64),
        ("prediction", np.frombuffer(data, pdt, 3 * n, i)),
        ("prediction covariances", np.frombuffer(data, cdt, 9 * n, i + pdt.itemsize * 3 * n)),
        ("goal map probs, raw or crossed", v[16:at_mean]),
        ("goal map weights, most likely mode or posterior", v[at_weights:]),
    ):
        if not math.isfinite(a.dot(a)):
            bad = a[~np.isfinite(a)]
            what = bad[0] if len(bad) else f"{np.abs(a).max():g}"
            return "nonfinite", f"{name} hold {what}; expected finite, of a sane size"
    p = f64.tolist()
    lo, hi = min(p[:g]), max(p[:g])
    if lo < 0.0 or (spec.normalised and hi > 1.0):
        want = "[0, 1]" if spec.normalised else ">= 0 (grid scores)"
        return "range", f"probs in [{lo}, {hi}]; expected {want}"
    if spec.normalised and abs(math.fsum(p[:g]) - 1.0) > 1e-6:
        return "range", f"probs sum to {math.fsum(p[:g])}; expected 1"
    if gl > 0 and (min(p[g:]) < 0.0 or max(p[g:]) > 1.0):
        return "range", f"learned posterior in [{min(p[g:])}, {max(p[g:])}]; expected [0, 1]"
    if data[_FAST.size : _FAST.size + 8 * g] != data[off + 128 : off + 128 + 8 * g]:
        return "mismatch", "the goal map's probs differ from the fast part's; expected the same"
    return None


_SEQ = struct.Struct("<q")
_REQ_HEAD = struct.Struct("<qqqq")  # after the sequence number: H, C, G, CRC
_REP_HEAD = struct.Struct("<qqq")  # sequence number, length, CRC


class _Mailbox:
    """One request and one reply slot in a shared file mapping (``/dev/shm`` where it exists),
    so that neither side makes a system call to hand over a prediction (a pipe's write and read
    cost 20 to 150 us each on this VM, more than the plain step).

    Each slot is written data first, its CRC-32 next, its sequence number last; a reader
    takes a slot only when the sequence number is the one it waits for *and* the CRC matches
    the data (a slot caught mid-write is read again on the next poll, on any memory model).
    Layout: request header ``int64 [seq, H, C, G, crc]``, then ``float64`` data
    (positions ``(H, 3)``, inputs ``(H, C)``, goals ``(G, 3)``); reply header
    ``int64 [seq, length, crc]``, then the :class:`PredictionResult` flattened by
    :func:`_pack` (unpickling its ten small arrays took 45 us warm).
    """

    REQ_FLOATS = 4096
    REP_BYTES = 1 << 18
    _REQ_DATA = 64
    _REP_HDR = _REQ_DATA + 8 * REQ_FLOATS
    _REP_DATA = _REP_HDR + 64
    SIZE = _REP_DATA + REP_BYTES

    def __init__(self, path: str, create: bool) -> None:
        import mmap

        fd = os.open(path, os.O_RDWR | (os.O_CREAT | os.O_EXCL if create else 0), 0o600)
        try:
            if create:
                os.ftruncate(fd, self.SIZE)
            self._mm = mmap.mmap(fd, self.SIZE)
        finally:
            os.close(fd)
        buf = self._mm
        self.req_hdr = np.ndarray((5,), np.int64, buf, 0)
        self.req = np.ndarray((self.REQ_FLOATS,), np.float64, buf, self._REQ_DATA)
        self.rep_hdr = np.ndarray((3,), np.int64, buf, self._REP_HDR)
        self.rep = memoryview(buf)[self._REP_DATA : self._REP_DATA + self.REP_BYTES]

    # -- the controller's side --------------------------------------------------------------
    def put_flat(self, ticket: int, h: int, c: int, g: int, values: list[float]) -> None:
        """A request as floats: ``H`` positions, ``H`` input frames of ``C``, ``G`` goals,
        row-major, in that order (one numpy call and a CRC on the control thread)."""
        n = len(values)
        if n != h * 3 + h * c + g * 3 or n > self.REQ_FLOATS:
            raise ConfigError(
                f"split='worker': a request of {n} floats (H={h}, C={c}, G={g}); expected "
                f"{h * 3 + h * c + g * 3}, at most {self.REQ_FLOATS}"
            )
        d = self.req
        d[:n] = values
        crc = zlib.crc32(d[:n].data) ^ (h << 40 | c << 20 | g)
        _REQ_HEAD.pack_into(self._mm, 8, h, c, g, crc)
        _SEQ.pack_into(self._mm, 0, ticket)  # last: the request is whole

    def get_raw(self, ticket: int) -> bytearray | None:
        """The reply to ``ticket`` as its checked copy (:func:`unpack_fast`, :func:`unpack_reply`
        read it), or None."""
        seq, n, crc = _REP_HEAD.unpack_from(self._mm, self._REP_HDR)
        if seq != ticket or not _FAST.size <= n <= self.REP_BYTES:
            return None
        data = bytearray(self.rep[:n])
        if zlib.crc32(data) != crc or _SEQ.unpack_from(self._mm, self._REP_HDR)[0] != ticket:
            return None
        return data

    # -- the child's side -------------------------------------------------------------------
    def get_request(self, last: int) -> tuple | None:
        hdr = self.req_hdr.copy()
        ticket, h, c, g, crc = (int(v) for v in hdr)
        if ticket == last or not (0 < h and 0 <= c and 0 < g):
            return None
        n = h * 3 + h * c + g * 3
        if n > self.REQ_FLOATS:
            return None
        d = self.req[:n].copy()
        if zlib.crc32(d.data) ^ (h << 40 | c << 20 | g) != crc or int(self.req_hdr[0]) != ticket:
            return None
        pos = d[: h * 3].reshape(h, 3)
        inp = d[h * 3 : h * 3 + h * c].reshape(h, c) if c else None
        return ticket, pos, inp, d[h * 3 + h * c :].reshape(g, 3)

    def put_reply(self, ticket: int, data: bytes) -> None:
        """A reply's bytes (:func:`pack_reply`) for ``ticket``."""
        if len(data) > self.REP_BYTES:
            raise ConfigError(f"split='worker': a reply of {len(data)} bytes is too big")
        hdr = self.rep_hdr
        hdr[0] = -1  # invalid while it is written
        self.rep[: len(data)] = data
        hdr[1], hdr[2] = len(data), zlib.crc32(data)
        hdr[0] = ticket

    def close(self) -> None:
        del self.req_hdr, self.req, self.rep_hdr
        self.rep.release()
        self._mm.close()
