"""Anti-alias decimation of the step-by-step output: a linear-phase FIR low-pass, chunk by chunk.

Output row ``r`` (time ``t0 + r N dt``, ``N = output_every``) is the centred FIR average

    y_r = sum_m h_m x[r N + (L - 1)/2 - m],   m = 0 .. L - 1,

of the step values ``x[i]`` (zero phase: no delay). Before step 0 and after the last step the
record is extended by its point reflection through the end value (``x[-k] = 2 x[0] - x[k]``), which
continues value and slope and so adds no step to the spectrum. The taps ``h`` (odd length ``L``)
are Kaiser-window designs (:func:`scipy.signal.firwin`, length and shape from
:func:`scipy.signal.kaiserord`; one stage, or two for a factor divisible by 2 or 3, see
:func:`design`) with the pass band up to ``0.4 f_out`` and the stop band from
``0.6 f_out`` (``f_out = 1/(N dt)``), ``ATTENUATION_DB`` deep, cut-off (-6 dB) at ``0.5 f_out``:
content above ``0.6 f_out``, which thinning would fold into ``[0, 0.4 f_out]``, is removed before
thinning, so spectra of the output are right up to ``0.4 f_out``. The chunks overlap by
``L - 1`` steps, so the result does not depend on the chunking. The taps of each design are kept
in a small cache file (:data:`CACHE_ENV`), so a run does not import :mod:`scipy.signal` again.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from tbmdyn.files import result_or_interrupt

ATTENUATION_DB = 120.0
PASS_FRACTION = 0.4
"""Pass-band edge as a fraction of the output rate; the stop band starts at ``1 - PASS_FRACTION``."""


@njit(cache=True, nogil=True, boundscheck=False)
def fir_rows(seg, taps, factor, out):
    """``out[r] = sum_l taps[l] seg[r factor + l]`` (each row a sum of axpys over the contiguous DOFs).

    The lags are taken four at a time, ``row += (c0 x0 + c1 x1) + (c2 x2 + c3 x3)``, then the
    remaining one by one: a row is read and written once per four lags instead of once per lag
    (the per-lag axpy was bound by those stores), 1.3-1.7x faster. The order of the sums is fixed
    by the taps alone, so a row is the same bit for bit however the steps reach the filter.
    """
    n = seg.shape[1]
    n_taps = taps.shape[0]
    for r in range(out.shape[0]):
        row = out[r]
        for i in range(n):
            row[i] = 0.0
        base = r * factor
        lag = 0
        while lag + 4 <= n_taps:
            c0, c1, c2, c3 = taps[lag], taps[lag + 1], taps[lag + 2], taps[lag + 3]
            s0, s1, s2, s3 = seg[base + lag], seg[base + lag + 1], seg[base + lag + 2], seg[base + lag + 3]
            for i in range(n):
                row[i] += (c0 * s0[i] + c1 * s1[i]) + (c2 * s2[i] + c3 * s3[i])
            lag += 4
        while lag < n_taps:
            c = taps[lag]
            src = seg[base + lag]
            for i in range(n):
                row[i] += c * src[i]
            lag += 1


@dataclass(frozen=True)
class FirStage:
    """One decimation stage: odd-length symmetric taps, ``L - 1`` a multiple of the factor."""

    taps: np.ndarray
    factor: int

    @property
    def half(self) -> int:
        return (len(self.taps) - 1) // 2


@dataclass(frozen=True)
class FirDesign:
    """The anti-alias filter: one stage, or two (``N = N1 M``, M = 2 or 3) which cost a
    quarter of one; ``taps`` is the equivalent single-rate impulse response ``H1(z) H2(z^N1)``."""

    stages: tuple[FirStage, ...]
    factor: int

    @property
    def taps(self) -> np.ndarray:
        out = self.stages[0].taps
        rate = self.stages[0].factor
        for st in self.stages[1:]:
            up = np.zeros((len(st.taps) - 1) * rate + 1)
            up[::rate] = st.taps
            out = np.convolve(out, up)
            rate *= st.factor
        return out

    def describe(self, dt: float) -> dict[str, object]:
        """Attributes for the dataset (Hz from the step ``dt``)."""
        f_out = 1.0 / (self.factor * dt)
        stages = " then ".join(f"{len(st.taps)} taps / {st.factor}" for st in self.stages)
        return {"output_filter": f"FIR low-pass, Kaiser window, {stages}, "
                                 f"{ATTENUATION_DB:g} dB stop band, zero phase, applied before thinning",
                "output_cutoff_hz": 0.5 * f_out, "output_passband_hz": PASS_FRACTION * f_out,
                "output_stopband_hz": (1.0 - PASS_FRACTION) * f_out}


CACHE_ENV = "TBMDYN_CACHE_DIR"
"""Folder of the designed taps (default ``$XDG_CACHE_HOME/tbmdyn``, else ``~/.cache/tbmdyn``)."""


def _cache_file(factor: int, width: float) -> Path:
    """Where the taps of one stage are kept between processes: designing them imports
    :mod:`scipy.signal` (and :mod:`scipy.stats`), several tenths of a second of every run's
    start. The name carries every input of the design and scipy's version."""
    import scipy

    root = os.environ.get(CACHE_ENV) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "tbmdyn")
    text = f"kaiser firwin {ATTENUATION_DB!r} {factor} {width!r} scipy {scipy.__version__}"
    return Path(root) / f"fir-{hashlib.sha256(text.encode()).hexdigest()[:20]}.npy"


def _cached_taps(path: Path | None) -> np.ndarray | None:
    if path is None or not path.is_file():
        return None
    try:
        taps = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None  # unreadable or half written: designed afresh
    ok = taps.ndim == 1 and taps.dtype == np.float64 and len(taps) % 2 == 1 and np.all(np.isfinite(taps))
    return np.ascontiguousarray(taps) if ok else None


def _keep_taps(path: Path | None, taps: np.ndarray) -> None:
    if path is None:
        return
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".fir-", suffix=".part")
        with os.fdopen(fd, "wb") as fh:
            np.save(fh, taps, allow_pickle=False)
        os.replace(tmp, path)  # whole or not at all: a reader never sees a half-written file
        tmp = None
    except OSError:  # a read-only home: designed again next time
        pass
    finally:  # an interrupt mid-write included
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def _stage(factor: int, width: float) -> FirStage:
    cache = _cache_file(factor, width)
    taps = _cached_taps(cache)
    if taps is None:
        taps = design_taps(factor, width)
        _keep_taps(cache, taps)
    return FirStage(taps, factor)


def design_taps(factor: int, width: float) -> np.ndarray:
    """The taps of one stage thinning by ``factor`` with transition ``width`` (Nyquist units):
    Kaiser window of :data:`ATTENUATION_DB` (:func:`scipy.signal.kaiserord`), odd length with
    ``L - 1`` a multiple of the factor, cut-off at ``1/factor`` (:func:`scipy.signal.firwin`)."""
    from scipy.signal import firwin, kaiserord

    numtaps, beta = kaiserord(ATTENUATION_DB, width)
    step = factor if factor % 2 == 0 else 2 * factor  # L - 1 a multiple of the factor, and even
    numtaps = -(-(numtaps - 1) // step) * step + 1  # odd: an integer delay, removed by centring
    return np.ascontiguousarray(firwin(numtaps, 1.0 / factor, window=("kaiser", beta)), dtype=float)


def design(factor: int) -> FirDesign:
    """The anti-alias filter for keeping every ``factor``-th step (``factor >= 2``).

    Each stage is designed for its own band edges, widths in Nyquist units of its input rate
    (the Kaiser transition band is centred on the cut-off). One stage, input rate
    ``factor f_out``: pass band to ``0.4 f_out``, stop band from ``0.6 f_out``, width
    ``0.2 f_out / (factor f_out / 2)``. Two stages (``factor = N1 M``): the first, at the step
    rate, keeps ``[0, 0.4 f_out]`` clean of what thinning by N1 folds into it (stop band from
    ``(M - 0.4) f_out``); the second is the one-stage filter for the factor M.
    """
    for m in (2, 3):
        if factor % m == 0 and factor // m >= 2:
            n1 = factor // m
            first = _stage(n1, 2.0 * (m - 2.0 * PASS_FRACTION) / factor)
            return FirDesign((first, _stage(m, _one_stage_width(m))), factor)
    return FirDesign((_stage(factor, _one_stage_width(factor)),), factor)


def _one_stage_width(factor: int) -> float:
    """Transition width (Nyquist units of the input) of a one-stage filter thinning by ``factor``:
    ``0.4 f_out .. 0.6 f_out`` at the input rate ``factor f_out``."""
    return 2.0 * (1.0 - 2.0 * PASS_FRACTION) / factor


class _StageDecimator:
    """One stage, fed in order. Its input samples live in one preallocated buffer (grown when a
    block does not fit, trimmed in place to what the next windows need); :meth:`region` hands
    the producer (the caller, or the previous stage) the rows to write into, :meth:`commit` adds
    them, and :meth:`emit` writes the output rows whose window is complete straight into the
    consumer's rows: no concatenation and no intermediate arrays, the same sums."""

    def __init__(self, stage: FirStage, n_in: int):
        self.stage = stage
        self.n_out = (n_in - 1) // stage.factor + 1
        self.buf: np.ndarray | None = None  # samples buf_start .. buf_start + fill - 1 in buf[:fill]
        self.fill = 0
        self._head: np.ndarray | None = None  # the first samples, until the start extension can be made
        self._staged: np.ndarray | None = None  # rows handed out by region() before the buffer exists
        self.buf_start = -stage.half
        self.next_row = 0

    def region(self, k: int, n: int) -> np.ndarray:
        """``k`` writable rows of ``n`` values for the next input samples (then :meth:`commit`)."""
        if self.buf is None:
            self._staged = np.empty((k, n))
            return self._staged
        need = self.fill + k
        if need > len(self.buf):
            grown = np.empty((max(need, 2 * len(self.buf)), n))
            grown[: self.fill] = self.buf[: self.fill]
            self.buf = grown
        return self.buf[self.fill : need]

    def commit(self, k: int) -> None:
        """The ``k`` rows of the last :meth:`region` hold the next input samples."""
        if self.buf is not None:
            self.fill += k
            return
        rows, self._staged = self._staged, None
        self._head = rows if self._head is None else np.concatenate([self._head, rows])
        if len(self._head) > self.stage.half:
            self._start(self._head)

    def _start(self, head: np.ndarray) -> None:
        """The buffer from the first samples and their start extension (room for a few blocks)."""
        h = self.stage.half
        self.buf = np.empty((max(4 * len(head), len(head) + 2 * h + 4 * self.stage.factor), head.shape[1]))
        self.buf[:h] = self._extension(head, start=True)
        self.buf[h : h + len(head)] = head
        self.fill = h + len(head)
        self._head = None

    def close(self) -> None:
        """No more input: extend the end (a record shorter than the window: both ends held)."""
        if self.buf is None and self._head is not None:
            self._start(self._head)
        if self.buf is None:
            return
        h = self.stage.half
        tail = self._extension(self.buf[: self.fill], start=False)
        self.region(h, self.buf.shape[1])[...] = tail
        self.fill += h

    def _extension(self, x: np.ndarray, *, start: bool) -> np.ndarray:
        """``half`` samples before the start or after the end: the record reflected through its end
        point (value and slope continue); held where the record is shorter."""
        h = self.stage.half
        if len(x) <= h:
            return np.repeat(x[:1] if start else x[-1:], h, axis=0)
        if start:
            return 2.0 * x[0] - x[h:0:-1]
        return 2.0 * x[-1] - x[-2 : -h - 2 : -1]

    def ready(self) -> int:
        """How many output rows have their whole window in the buffer."""
        if self.buf is None:
            return 0
        end = self.buf_start + self.fill  # first sample not in the buffer
        last = min((end - 1 - self.stage.half) // self.stage.factor, self.n_out - 1)
        return max(0, last + 1 - self.next_row)

    def emit(self, out: np.ndarray) -> None:
        """Rows ``next_row ..`` into ``out`` (``len(out)`` of them, at most :meth:`ready`):
        ``y_r = sum_l h_l x[r N - half + l]`` (:func:`fir_rows`)."""
        N, half = self.stage.factor, self.stage.half
        nr = len(out)
        if nr:
            off = self.next_row * N - half - self.buf_start
            fir_rows(self.buf[off : off + (nr - 1) * N + 2 * half + 1], self.stage.taps, N, out)
            self.next_row += nr

    def trim(self) -> None:
        """Keep only what the next rows' windows need (moved to the front of the buffer)."""
        drop = self.next_row * self.stage.factor - self.stage.half - self.buf_start
        if self.buf is None or drop <= 0:
            return
        keep = max(0, self.fill - drop)
        if keep:
            self.buf[:keep] = self.buf[self.fill - keep : self.fill].copy()
        self.fill = keep
        self.buf_start += drop


class FirDecimator:
    """Filters and thins one system's step values, fed in order, block by block, through the
    stages of ``fir``: ``push(rows)`` (first call: from step 0) writes every output row that is
    complete into ``out``; ``finish()`` writes the rest (the end extended by reflection)."""

    def __init__(self, fir: FirDesign, n_steps: int, out: np.ndarray):
        self.stages = []
        n_in = n_steps + 1
        for st in fir.stages:
            self.stages.append(_StageDecimator(st, n_in))
            n_in = self.stages[-1].n_out
        self.out = out
        self.next_row = 0

    def push(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows)
        first = self.stages[0]
        first.region(len(rows), rows.shape[1])[...] = rows
        first.commit(len(rows))
        self._flow(final=False)

    def finish(self) -> None:
        self._flow(final=True)

    def _flow(self, *, final: bool) -> None:
        """Each stage's complete rows into the next stage (the last: into ``out``), in order."""
        n = self.out.shape[1]
        for i, st in enumerate(self.stages):
            if final:
                st.close()
            k = st.ready()
            if k:
                if i + 1 < len(self.stages):
                    nxt = self.stages[i + 1]
                    st.emit(nxt.region(k, n))
                    nxt.commit(k)
                else:
                    st.emit(self.out[self.next_row : self.next_row + k])
                    self.next_row += k
            if not final:
                st.trim()


def _push_block(decimators: list[list[FirDecimator]], buffers: list[np.ndarray], rows: int) -> None:
    for b, decs in enumerate(decimators):
        for dec, buf in zip(decs, buffers, strict=False):
            dec.push(buf[b, :rows])


class DecimationPipeline:
    """The kernel's full-rate blocks filtered in a worker thread while the kernel integrates the next.

    ``decimators[b]`` are system ``b``'s decimators (displacement, velocity[, acceleration]) fed
    from ``buffers`` ``(B, rows, n)`` in that order. Two sets of buffers take turns: the kernel
    writes one (:meth:`buffers`) while the worker filters the other (the numba kernels of both
    release the interpreter lock, so they run on two cores). The blocks reach the decimators in
    the order they were written, so the output is that of filtering in line. Without decimators
    it is one set of buffers and nothing runs in the background.
    """

    def __init__(self, decimators: list[list[FirDecimator]], buffers: list[np.ndarray]):
        self.decimators = decimators
        self._sets = [buffers, [np.empty_like(a) for a in buffers]] if decimators else [buffers]
        self._pending: list = [None] * len(self._sets)
        self._turn = 0
        self._pool = None
        if decimators:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="tbmdyn-fir")

    def buffers(self) -> list[np.ndarray]:
        """The buffers the kernel writes next (their previous block is filtered by then)."""
        job, self._pending[self._turn] = self._pending[self._turn], None
        if job is not None:
            result_or_interrupt(job)
        return self._sets[self._turn]

    def submit(self, rows: int) -> None:
        """The first ``rows`` rows of the buffers of :meth:`buffers` are written: filter them."""
        if self._pool is None:
            return
        self._pending[self._turn] = self._pool.submit(_push_block, self.decimators, self._sets[self._turn], rows)
        self._turn = (self._turn + 1) % len(self._sets)

    def drain(self) -> None:
        """Wait until every submitted block is filtered (re-raises a failure of the worker)."""
        for k in range(len(self._sets)):
            job = self._pending[(self._turn + k) % len(self._sets)]  # oldest first
            self._pending[(self._turn + k) % len(self._sets)] = None
            if job is not None:
                result_or_interrupt(job)

    def close(self) -> None:
        """Stop the worker after its last block (also on an error: nothing writes afterwards)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def abandon(self) -> None:
        """Stop the worker without waiting for it: the caller is unwinding (an interrupt, a failure).
        Waiting could hang: an interrupt can leave a lock held (numba's compiler lock, an import
        lock) that the block in flight waits for."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
