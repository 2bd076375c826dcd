"""Can a record of operation identify a model mode? A bound computed from the model alone.

The identification (:mod:`tbmdyn.analysis.oma`) either finds a mode or not; whether it *could*
is a property of the machine, the loads, the sensors, their noise and the record's length, and is
computed here without it (docs/model.md §17, "Observable"):

1. **Response spectrum at the sensors.** The generalized cutting loads of the machine's load model
   (:func:`tbmdyn.excitation.loads.make_loads`, the loads the time response uses, seeded) give
   their cross-spectral matrix ``S_FF(f)`` (Welch). The time-domain system (speed loops, mean mesh
   stiffness) in first-order form gives each mode group's transfer to the sensors,

       H_g(w) = (i w)^k c [V_g diag(1 / (i w - lambda)) P_g + conj],   P_g = (W_g^H V_g)^-1 W_g^H B,

   with ``V``/``W`` the right/left eigenvectors (the speed loops make C non-symmetric), ``k`` the
   sensor's derivative. The sensors' spectral matrix is ``S(f) = H S_FF H^H + N`` with ``H`` the
   sum over all groups and ``N`` the sensor noise: white, independent per channel, of variance
   ``(noise * rms_i)^2`` spread over ``0 .. fs / 2`` (the noise model of the simulated records,
   a fraction of each channel's RMS).
2. **Cramér-Rao bound.** A Gaussian record of length ``T`` has the Whittle Fisher information

       I_ab = T * integral tr(S^-1 dS/da S^-1 dS/db) df

   for parameters ``a, b`` of the spectrum. The parameters are, for the group and for every
   excited group whose half-power band is within two bandwidths of its own, the natural frequency,
   the damping ratio and the amplitude (a factor on ``H_h``): the neighbours' parameters are
   unknown to any identification, so they stay in the information matrix, and two modes whose
   spectra overlap share it (the bound grows as they become harder to tell apart). The relative
   1-sigma bound of the group's frequency is ``sqrt((I^-1)_ff) / f``: no unbiased estimate from
   such a record scatters less.
   That bound (:func:`fisher_bound`) knows the sensor shapes. :func:`shape_bound` adds what no
   identification from operation knows: each member's sensor shape off its group's span, a
   constant Hermitian change of the modal-force matrix over the near poles and their conjugates,
   and each channel's noise level. It gives the frequency's bound and, from the shape block of
   the inverse information, the expected MAC ``E[1 / (1 + |delta_perp|^2 / |phi|^2)]`` and the
   probability ``P(MAC >= mac_required)``, upper bounds of any unbiased estimate's.
3. **Rule.** A group is *observable* when ``confidence * crb <= tolerance`` (defaults 3 and 1 %:
   an efficient estimate is inside the issue's 1 % with 99.7 % probability), ``crb`` the bound
   with the shapes unknown, and an efficient estimate of its shape reaches ``mac_required`` (0.9)
   with the same probability (:func:`coverage`, 0.9973 for 3 sigma); the reason names the bound
   that fails. The expected MAC alone would not do: at an expected 0.93 one record in five misses
   0.9 however good the estimator. The table also gives ``snr``, the group's response power inside
   its half-power band against the noise there, summed over the channels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg as sla

from tbmdyn.analysis.mac_statistics import coverage, expected_mac, mac_probability
from tbmdyn.errors import InputError
from tbmdyn.measurement.sensors import SensorSet, observation_matrix
from tbmdyn.model.tbm import TBMModel

__all__ = ["ModalSystem", "Observability", "ShapeBound", "complement", "fisher_bound", "group_modes", "load_spectrum",
           "modal_system", "observability", "observability_reason", "sensor_shapes", "shape_bound",
           "status_with_reason"]

GROUP_TOLERANCE = 1e-4
"""Relative frequency difference below which two modes count as one repeated frequency (as in
:mod:`tbmdyn.analysis.compare`)."""


def group_modes(frequency_hz: np.ndarray, tolerance: float = GROUP_TOLERANCE) -> list[list[int]]:
    """Indices of ``frequency_hz`` (ascending) grouped into repeated frequencies."""
    groups: list[list[int]] = []
    for i, f in enumerate(frequency_hz):
        if groups and f > 0 and abs(f / frequency_hz[groups[-1][0]] - 1.0) <= tolerance:
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


@dataclass(frozen=True)
class ModalSystem:
    """``M q'' + C q' + K q = inputs @ u`` seen by sensors ``y = obs d^k q / dt^k``, in mode groups.

    Each group (a conjugate pair of eigenvalues, a repeated frequency's pairs joined, or a real
    eigenvalue) keeps its eigenvalues ``lam``, its sensor shapes ``obs V_d`` and its modal
    participations ``P = (W^H V)^-1 W^H B`` (right/left eigenvectors ``V``/``W`` of the
    first-order system, ``B = [0; M^-1 inputs]``). Built by :func:`modal_system`.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    obs: np.ndarray
    derivative: np.ndarray
    inputs: np.ndarray
    lam: tuple[np.ndarray, ...]
    out: tuple[np.ndarray, ...]
    participation: tuple[np.ndarray, ...]
    natural_hz: np.ndarray
    damping: np.ndarray
    reach: np.ndarray
    """Per group, ``|V_d P| |lambda|``: the scale of its response per unit input (0: not excited)."""

    @property
    def excited(self) -> np.ndarray:
        """Per group, True unless its response to the inputs is zero to rounding (1e-9 of the largest)."""
        return self.reach >= 1e-9 * max(float(self.reach.max()), 1e-300)

    def gain(self, f_hz: np.ndarray) -> np.ndarray:
        iw = 2j * math.pi * np.asarray(f_hz, float)
        return iw[:, None, None] ** self.derivative[None, :, None]  # (bins, sensors, 1)

    def transfer(self, g: int, f_hz: np.ndarray, what: str = "H") -> np.ndarray:
        """(bins, sensors, inputs) group ``g``'s transfer ``H_g`` (``what="H"``) or its derivative by
        the group's natural frequency in Hz (``"f"``) or by its damping ratio (``"zeta"``)."""
        iw = 2j * math.pi * np.asarray(f_hz, float)
        lg, out, P = self.lam[g], self.out[g], self.participation[g]
        real = bool(np.all(np.abs(lg.imag) <= 1e-12 * np.abs(lg)))
        power, dl = 1, np.ones_like(lg)
        if what != "H":
            if real:
                return np.zeros((len(iw), out.shape[0], P.shape[1]), complex)
            wn, z = 2 * math.pi * self.natural_hz[g], self.damping[g]
            power = 2  # d/d lambda of 1 / (i w - lambda) = 1 / (i w - lambda)^2
            if what == "f":
                dl = lg / self.natural_hz[g]  # lambda scales with the natural frequency at a fixed zeta
            elif what == "zeta":
                dl = np.full_like(lg, wn * (-1.0 - 1j * z / math.sqrt(max(1.0 - z * z, 1e-12))))
            else:
                raise ValueError(f"what must be 'H', 'f' or 'zeta', got {what!r}")
        p = dl[None, :] / (iw[:, None] - lg[None, :]) ** power
        term = np.einsum("sr,br,rm->bsm", out, p, P)
        if not real:  # the conjugate poles: the response of a real system is real
            cp = np.conj(dl)[None, :] / (iw[:, None] - np.conj(lg)[None, :]) ** power
            term = term + np.einsum("sr,br,rm->bsm", np.conj(out), cp, np.conj(P))
        return term * self.gain(f_hz)

    def total(self, f_hz: np.ndarray) -> np.ndarray:
        """(bins, sensors, inputs) the transfer of the whole system by direct solution
        ``obs (i w)^k (K - w^2 M + i w C)^-1 inputs`` (all modes, also those far from ``f_hz``)."""
        w = 2 * math.pi * np.asarray(f_hz, float)
        out = np.empty((len(w), self.obs.shape[0], self.inputs.shape[1]), complex)
        for i, wi in enumerate(w):
            out[i] = self.obs @ np.linalg.solve(self.K - wi * wi * self.M + 1j * wi * self.C, self.inputs)
        return out * self.gain(f_hz)


def modal_system(M: np.ndarray, C: np.ndarray, K: np.ndarray, obs: np.ndarray, derivative: Sequence[int],
                 inputs: np.ndarray) -> ModalSystem:
    """The :class:`ModalSystem` of (M, C, K) with sensors ``obs`` (derivative order per row) and
    load inputs ``inputs`` (n, m), groups in ascending natural frequency."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam, W, V = sla.eig(A, left=True, right=True)
    B = np.vstack([np.zeros_like(inputs, dtype=float), Minv @ inputs])
    keep = np.flatnonzero(lam.imag >= 0)
    order = keep[np.argsort(np.abs(lam[keep]), kind="stable")]
    groups = group_modes(np.abs(lam[order]) / (2 * math.pi))
    lams, outs, parts, fn, zeta, reach = [], [], [], [], [], []
    for members in groups:
        idx = order[members]
        Vg, Wg, lg = V[:, idx], W[:, idx], lam[idx]
        P = np.linalg.solve(Wg.conj().T @ Vg, Wg.conj().T @ B)
        lams.append(lg)
        outs.append(obs @ Vg[:n])
        parts.append(P)
        wn = float(np.mean(np.abs(lg)))
        fn.append(wn / (2 * math.pi))
        zeta.append(float(np.mean(-lg.real / np.abs(lg))))
        reach.append(float(np.linalg.norm(Vg[:n] @ P)) * wn)
    return ModalSystem(M=M, C=C, K=K, obs=np.asarray(obs, float), derivative=np.asarray(derivative, int),
                       inputs=np.asarray(inputs, float), lam=tuple(lams), out=tuple(outs),
                       participation=tuple(parts), natural_hz=np.array(fn), damping=np.array(zeta),
                       reach=np.array(reach))


def load_spectrum(tbm: TBMModel, *, seconds: float = 120.0, sample_rate_hz: float = 500.0,
                  resolution_hz: float = 0.125, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cross-spectral density of the machine's generalized cutting loads (the loads the time
    response uses), from ``seconds`` of them at ``sample_rate_hz``.

    Returns ``(frequency_hz, csd, inputs)``: csd (bins, m, m) in N^2/Hz (N^2 m^2/Hz for moments)
    on the m DOFs the loads act on, ``inputs`` (n, m) their columns of the identity.
    """
    from tbmdyn.analysis.oma_refine import welch_csd
    from tbmdyn.excitation.loads import make_loads

    machine = tbm.machine
    if seed is not None:
        machine = machine.model_copy(deep=True)
        machine.loads.seed = int(seed)
    t = np.arange(round(seconds * sample_rate_hz)) / sample_rate_hz
    f = make_loads(machine).body_loads(t).generalized(tbm.dofs)  # (times, n)
    f = f - f.mean(axis=0)
    loaded = np.flatnonzero(np.std(f, axis=0) > 1e-12 * max(float(np.std(f, axis=0).max()), 1e-300))
    freq, csd = welch_csd(f[:, loaded], sample_rate_hz, round(sample_rate_hz / resolution_hz))
    inputs = np.zeros((len(tbm.dofs), len(loaded)))
    inputs[loaded, np.arange(len(loaded))] = 1.0
    return freq, csd, inputs


def _interp_csd(freq: np.ndarray, csd: np.ndarray, f_new: np.ndarray) -> np.ndarray:
    flat = csd.reshape(len(freq), -1)
    re = np.stack([np.interp(f_new, freq, flat[:, j].real) for j in range(flat.shape[1])], axis=1)
    im = np.stack([np.interp(f_new, freq, flat[:, j].imag) for j in range(flat.shape[1])], axis=1)
    return (re + 1j * im).reshape(len(f_new), *csd.shape[1:])


def _window(system: ModalSystem, g: int, load_freq: np.ndarray, load_csd: np.ndarray, noise_psd: np.ndarray,
            bins: int, half_widths: float):
    """The bins about group ``g``, the loads' and the sensors' spectral matrices there, the whole
    transfer and the excited groups whose half-power bands lie within two bandwidths of ``g``'s
    (``g`` first)."""
    f0, z0 = float(system.natural_hz[g]), float(system.damping[g])
    half = max(z0, 1e-4) * f0
    fw = np.linspace(max(f0 - half_widths * half, 1e-3 * f0), f0 + half_widths * half, bins)
    Sff = _interp_csd(load_freq, load_csd, fw)
    H = system.total(fw)
    S = H @ Sff @ np.conj(np.swapaxes(H, 1, 2)) + np.diag(np.asarray(noise_psd, float))[None]
    exc = system.excited
    near = [h for h in range(len(system.natural_hz)) if exc[h] and system.damping[h] < 1.0
            and abs(system.natural_hz[h] - f0) <= 2.0 * (half + system.damping[h] * system.natural_hz[h])]
    return fw, Sff, H, S, [g] + [h for h in near if h != g]


def _spectrum_change(dH: np.ndarray, Sff: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``dS = dH S_FF H^H + H S_FF dH^H`` (bins, sensors, sensors)."""
    dS = dH @ Sff @ np.conj(np.swapaxes(H, 1, 2))
    return dS + np.conj(np.swapaxes(dS, 1, 2))


def _information(S: np.ndarray, dS: Sequence[np.ndarray], duration_s: float, df: float) -> np.ndarray:
    """The Whittle information ``T df sum_k tr(S_k^-1 dS_a S_k^-1 dS_b)`` of the changes ``dS``."""
    X = np.array([np.linalg.solve(S, d) for d in dS])  # (p, bins, m, m)
    A = X.reshape(len(X), -1)
    B = np.swapaxes(X, 2, 3).reshape(len(X), -1)
    F = duration_s * df * np.real(A @ B.T)
    return 0.5 * (F + F.T)


def _covariance(F: np.ndarray) -> np.ndarray:
    """``F^-1`` (a pseudo-inverse in the directions with no information, after scaling ``F`` to a
    unit diagonal so that parameters of any unit weigh alike)."""
    d = np.sqrt(np.maximum(np.diag(F), 1e-300))
    return np.linalg.pinv(F / np.outer(d, d), rcond=1e-12, hermitian=True) / np.outer(d, d)


def fisher_bound(system: ModalSystem, g: int, load_freq: np.ndarray, load_csd: np.ndarray, noise_psd: np.ndarray,
                 duration_s: float, *, bins: int = 400, half_widths: float = 6.0) -> tuple[float, float, list[int]]:
    """Cramér-Rao bound of group ``g``'s natural frequency from a record of ``duration_s``, the
    sensor shapes taken as known.

    The Whittle information ``T sum tr(S^-1 dS_a S^-1 dS_b) df`` over ``bins`` bins spanning
    ``half_widths`` half-power half-widths either side of the group, for the natural frequency,
    damping ratio and amplitude of ``g`` and of the excited groups whose half-power bands lie
    within two bandwidths of its own (module docstring). ``noise_psd`` (sensors,) one-sided,
    per channel. Returns ``(relative 1-sigma bound of f_g, snr, neighbour groups)``: ``snr`` is
    ``sum_i P_i / (N_i 2 zeta f)``, the group's power ``P_i`` in its half-power band over the noise.
    :func:`shape_bound` counts the shapes and the modal forces as unknown too.
    """
    f0, z0 = float(system.natural_hz[g]), float(system.damping[g])
    half = max(z0, 1e-4) * f0
    fw, Sff, H, S, near = _window(system, g, load_freq, load_csd, noise_psd, bins, half_widths)
    df = float(fw[1] - fw[0])
    dS = [_spectrum_change(system.transfer(h, fw, what), Sff, H) for h in near for what in ("f", "zeta", "H")]
    F = _information(S, dS, duration_s, df)
    # the information on f_g left after the other parameters are estimated too (Schur complement);
    # none (a node at every sensor) is an infinite bound
    info = float(F[0, 0] - F[0, 1:] @ np.linalg.pinv(F[1:, 1:], rcond=1e-12, hermitian=True) @ F[1:, 0])
    crb = 1.0 / (math.sqrt(info) * f0) if info > 1e-12 * max(float(F[0, 0]), 1e-300) else math.inf
    Hg = system.transfer(g, fw, "H")
    Sg = np.real(np.einsum("bsm,bmn,bsn->bs", Hg, Sff, np.conj(Hg)))  # (bins, sensors) auto-spectra
    inside = np.abs(fw - f0) <= half
    power = Sg[inside].sum(axis=0) * df
    snr = float(np.sum(power / np.maximum(np.asarray(noise_psd, float) * 2 * half, 1e-300)))
    return crb, snr, near


@dataclass(frozen=True)
class ShapeBound:
    """:func:`shape_bound` of one group: what an unbiased estimate that knows neither the shapes
    nor the modal forces nor the noise levels can reach.

    ``crb`` relative 1-sigma bound of the natural frequency; ``mac_loss`` per member mode, the
    first-order expected MAC loss ``tr(Cov(delta_perp)) / |phi|^2``; ``expected_mac`` per member,
    ``E[1 / (1 + |delta_perp|^2 / |phi|^2)]`` for Gaussian errors of the bound's covariance (an
    upper bound of the expected MAC of any unbiased estimate, docs/model.md §17); ``near`` the
    groups fitted together (``g`` first); ``parameters`` the size of the information matrix.
    """

    crb: float
    mac_loss: np.ndarray
    expected_mac: np.ndarray
    near: list[int]
    parameters: int
    mac_probability: np.ndarray | None = None
    """Per member, :func:`mac_probability` of the bound's covariance: the largest probability with
    which an unbiased estimate with Gaussian errors reaches ``mac_required``."""


def sensor_shapes(system: ModalSystem, g: int) -> np.ndarray:
    """(sensors, modes of ``g``) the group's shapes in each sensor's quantity, ``obs psi lambda^k``
    (the shapes :func:`tbmdyn.analysis.compare.model_modes` compares)."""
    return system.out[g] * system.lam[g][None, :] ** system.derivative[:, None]


def complement(shapes: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """(sensors, sensors - rank) an orthonormal basis of the complement of the span of ``shapes``."""
    U, s, _ = np.linalg.svd(shapes, full_matrices=True)
    rank = int(np.sum(s > rtol * max(float(s.max(initial=0.0)), 1e-300)))
    return U[:, rank:]


def _shape_change(system: ModalSystem, g: int, r: int, u: np.ndarray, fw: np.ndarray) -> np.ndarray:
    """(bins, sensors, inputs) ``dH`` of a change ``u`` (sensors, complex) of member ``r``'s sensor
    shape ``obs psi lambda^k`` (its conjugate pole's shape changes by ``conj(u)``)."""
    iw = 2j * math.pi * fw
    lam = system.lam[g][r]
    du = u / lam ** system.derivative  # the change of obs psi
    p = system.participation[g][r]
    term = du[None, :, None] * p[None, None, :] / (iw - lam)[:, None, None]
    if abs(lam.imag) > 1e-12 * abs(lam):
        term = term + np.conj(du)[None, :, None] * np.conj(p)[None, None, :] / (iw - np.conj(lam))[:, None, None]
    return term * system.gain(fw)


def _modal_columns(system: ModalSystem, groups: Sequence[int], fw: np.ndarray) -> np.ndarray:
    """(bins, sensors, 2 n) ``c_a = (i w)^k obs psi_a / (i w - lambda_a)`` over the members of
    ``groups`` and their conjugate poles: ``S`` changes by ``C dQ C^H`` with the modal forces."""
    iw = 2j * math.pi * fw
    cols = []
    for h in groups:
        for lam, out in zip(system.lam[h], system.out[h].T, strict=True):
            cols.append(out[None, :] / (iw - lam)[:, None])
            cols.append(np.conj(out)[None, :] / (iw - np.conj(lam))[:, None])
    return np.stack(cols, axis=2) * system.gain(fw)[:, :, :1]


def _force_changes(C: np.ndarray) -> list[np.ndarray]:
    """``C E C^H`` for a real basis ``E`` of the Hermitian matrices (the modal-force matrix's entries)."""
    out = []
    na = C.shape[2]
    for a in range(na):
        for b in range(a, na):
            outer = C[:, :, a, None] * np.conj(C[:, None, :, b])
            if a == b:
                out.append(outer)
            else:
                out.append(outer + np.conj(np.swapaxes(outer, 1, 2)))
                out.append(1j * (outer - np.conj(np.swapaxes(outer, 1, 2))))
    return out


def shape_bound(system: ModalSystem, g: int, load_freq: np.ndarray, load_csd: np.ndarray, noise_psd: np.ndarray,
                duration_s: float, *, bins: int = 400, half_widths: float = 6.0,
                shapes_known: bool = False, noise_known: bool = False, mac_required: float = 0.9) -> ShapeBound:
    """Cramér-Rao bounds of group ``g``'s frequency and shapes when the shapes, the modal forces and
    the noise levels are unknown as well (docs/model.md §17, "Observable").

    The parameters, for ``g`` and every excited group whose half-power band lies within two
    bandwidths of its own: natural frequency and damping ratio per group; per member mode the
    change of its sensor shape ``phi = obs psi lambda^k`` off the span of its group's shapes
    (real and imaginary parts on an orthonormal basis of the complement, the part along the span
    being a modal force's); a constant Hermitian change ``dQ`` of the modal-force matrix over the
    poles and their conjugates (``dS = C dQ C^H``, the input spectral level and the forces'
    coherence); the noise level of each channel. ``shapes_known`` leaves the shapes out,
    ``noise_known`` the noise levels (limits that tests check against closed forms).

    Returns
    -------
    ShapeBound
        The relative 1-sigma bound of ``f_g``, and per member of ``g`` the expected MAC loss (first
        order) and the upper bound of the expected MAC.
    """
    fw, Sff, H, S, near = _window(system, g, load_freq, load_csd, noise_psd, bins, half_widths)
    df = float(fw[1] - fw[0])
    dS = [_spectrum_change(system.transfer(h, fw, what), Sff, H) for h in near for what in ("f", "zeta")]
    blocks = []  # (member of g, slice of its shape coordinates)
    for h in near if not shapes_known else []:
        basis = complement(sensor_shapes(system, h))
        for r in range(len(system.lam[h])):
            start = len(dS)
            for j in range(basis.shape[1]):
                for unit in (1.0, 1j):
                    dS.append(_spectrum_change(_shape_change(system, h, r, unit * basis[:, j], fw), Sff, H))
            if h == g:
                blocks.append(slice(start, len(dS)))
    dS += _force_changes(_modal_columns(system, near, fw))
    noise = np.asarray(noise_psd, float)
    for i in range(0 if noise_known else len(noise)):
        e = np.zeros((len(noise), len(noise)))
        e[i, i] = noise[i]
        dS.append(np.broadcast_to(e, S.shape))
    cov = _covariance(_information(S, dS, duration_s, df))
    f0 = float(system.natural_hz[g])
    crb = math.sqrt(max(float(cov[0, 0]), 0.0)) / f0 if np.isfinite(cov[0, 0]) else math.inf
    norms = np.linalg.norm(sensor_shapes(system, g), axis=0) ** 2
    if shapes_known:
        loss, mac, prob = np.zeros(len(norms)), np.ones(len(norms)), np.ones(len(norms))
    else:
        loss = np.array([float(np.trace(cov[b, b])) / n for b, n in zip(blocks, norms, strict=True)])
        mac = np.array([expected_mac(cov[b, b] / n) for b, n in zip(blocks, norms, strict=True)])
        prob = np.array([mac_probability(cov[b, b] / n, mac_required) for b, n in zip(blocks, norms, strict=True)])
    return ShapeBound(crb=crb, mac_loss=loss, expected_mac=mac, near=near, parameters=len(dS), mac_probability=prob)


@dataclass(frozen=True)
class Observability:
    """Per model mode group in the band: whether a record can identify it (module docstring).

    Arrays over the groups: ``frequency_hz`` (natural), ``damping_ratio``, ``excited`` (the loads
    move it), ``crb`` (relative 1-sigma Cramér-Rao bound of its frequency with the shapes, the modal
    forces and the noise levels unknown, :func:`shape_bound`; NaN when not excited),
    ``crb_known_shapes`` (the same with the shapes known, :func:`fisher_bound`), ``expected_mac``
    (the upper bound of the expected MAC of its shape, the best member of a repeated group),
    ``mac_probability`` (the upper bound of the probability that its shape reaches
    ``mac_required``, :func:`mac_probability`; the best member),
    ``snr`` (its half-power-band power over the noise there, summed over the channels),
    ``observable`` (``confidence * crb <= tolerance`` and ``mac_probability >= coverage(confidence)``),
    ``reasons`` (why not: the bound that fails, "" when observable), ``labels`` (1-based numbers
    among the band's modes, as in :func:`tbmdyn.analysis.compare.model_modes`).
    """

    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    excited: np.ndarray
    crb: np.ndarray
    snr: np.ndarray
    observable: np.ndarray
    labels: tuple[str, ...]
    channels: tuple[str, ...]
    duration_s: float
    sample_rate_hz: float
    noise: float
    tolerance: float = 0.01
    confidence: float = 3.0
    crb_known_shapes: np.ndarray | None = None
    expected_mac: np.ndarray | None = None
    reasons: tuple[str, ...] = ()
    mac_required: float = 0.9
    mac_probability: np.ndarray | None = None

    def at(self, frequency_hz: float) -> int | None:
        """The group whose natural frequency is ``frequency_hz`` (to 1e-6 relative), or None."""
        if not len(self.frequency_hz):
            return None
        i = int(np.argmin(np.abs(self.frequency_hz / frequency_hz - 1.0)))
        return i if abs(self.frequency_hz[i] / frequency_hz - 1.0) <= 1e-6 else None

    def to_pandas(self) -> pd.DataFrame:
        """One row per group: mode, frequency, damping, excited, crb, crb_known_shapes, expected_mac,
        mac_probability, snr, observable, reason."""
        n = len(self.labels)
        nan = np.full(n, math.nan)
        return pd.DataFrame({"model_mode": list(self.labels), "model_hz": self.frequency_hz,
                             "model_damping": self.damping_ratio, "excited": self.excited, "crb": self.crb,
                             "crb_known_shapes": nan if self.crb_known_shapes is None else self.crb_known_shapes,
                             "expected_mac": nan if self.expected_mac is None else self.expected_mac,
                             "mac_probability": nan if self.mac_probability is None else self.mac_probability,
                             "snr": self.snr, "observable": self.observable,
                             "reason": list(self.reasons) if self.reasons else [""] * n})


def observability(tbm: TBMModel, sensors: SensorSet, *, duration_s: float, sample_rate_hz: float,
                  channel_rms: Sequence[float], noise: float = 0.05, band_hz: tuple[float, float] = (2.0, 100.0),
                  tolerance: float = 0.01, confidence: float = 3.0, mac_required: float = 0.9,
                  load_seconds: float = 120.0) -> Observability:
    """Which of ``tbm``'s mode groups in ``band_hz`` a record of ``duration_s`` on ``sensors``
    can identify within ``tolerance`` (module docstring), from the model alone.

    Parameters
    ----------
    tbm : TBMModel
        The machine (:func:`tbmdyn.api.build`); its time-domain system (speed loops, mean mesh
        stiffness) and its cutting loads.
    sensors : SensorSet
        The channels (motion sensors; torque channels are not model outputs and are left out).
    duration_s : float
        Length of the record, s.
    sample_rate_hz : float
        Its sample rate, Hz (the noise spreads over ``0 .. fs / 2``).
    channel_rms : sequence of float
        RMS of each motion channel, SI (the record's, or a simulation's); the noise of channel i
        is ``noise * channel_rms[i]``.
    noise : float
        Sensor noise as a fraction of each channel's RMS (the simulated records' 5 %).
    band_hz : (float, float)
        The modes looked at, Hz.
    tolerance, confidence : float
        The frequency is determined when ``confidence * crb <= tolerance``.
    mac_required : float
        The shape is determined when an efficient estimate reaches this MAC (the issue's 0.9) with
        the frequency rule's probability, :func:`coverage` of ``confidence``.
    load_seconds : float
        Seconds of the load model behind its spectrum (0.125 Hz Welch resolution).

    Returns
    -------
    Observability
        Per group: excited, Cramér-Rao bounds of the frequency (shapes unknown and known), the
        expected MAC and the probability of reaching ``mac_required``, SNR, observable and the
        reason when not.

    Examples
    --------
    The axial accelerometer on the center block sees the cutterhead's axial mode near 69 Hz; the
    motor speed sensor on motor 1 does not (its share of that mode is nil):

    >>> import tbmdyn
    >>> from tbmdyn.measurement.sensors import sensors_from_dict
    >>> tbm = tbmdyn.build(tbmdyn.load_machine())
    >>> one = lambda q, u, d: sensors_from_dict({"sensor": [{"channel": "A", "quantity": q, "unit": u, "dof": d}]})
    >>> z = observability(tbm, one("acceleration", "m/s^2", "center.z"), duration_s=60.0, sample_rate_hz=1000.0,
    ...                   channel_rms=[1.0], band_hz=(60.0, 80.0), load_seconds=20.0)
    >>> z.to_pandas()[["model_mode", "observable"]].values.tolist()
    [['1', True]]
    """
    from tbmdyn.analysis.response import speed_loop_matrices

    if not (duration_s > 0 and sample_rate_hz > 0 and noise >= 0):
        raise InputError("duration, sample rate must be > 0 and noise >= 0", key="noise")
    motion = sensors.motion_sensors
    rms = np.asarray(channel_rms, float)
    if rms.shape != (len(motion),):
        raise ValueError(f"channel_rms needs one value per motion channel ({len(motion)}), got {rms.shape}")
    C, K = speed_loop_matrices(tbm)
    obs = observation_matrix(sensors, tbm)
    freq, csd, inputs = load_spectrum(tbm, seconds=load_seconds, sample_rate_hz=max(2.5 * band_hz[1], 100.0))
    system = modal_system(tbm.matrices.M, C, K, obs, [s.derivative for s in motion], inputs)
    # a noise floor of zero would make S singular where the loads are rank deficient: 1e-12 of the RMS
    noise_psd = (np.maximum(noise, 1e-6) * np.maximum(rms, 1e-300)) ** 2 / (0.5 * sample_rate_hz)
    inband = [g for g in range(len(system.natural_hz)) if band_hz[0] <= system.natural_hz[g] <= band_hz[1]
              and system.damping[g] < 1.0]
    crb, known, mac, prob = (np.full(len(inband), math.nan) for _ in range(4))
    snr = np.zeros(len(inband))
    for i, g in enumerate(inband):
        if system.excited[g]:
            known[i], snr[i], _ = fisher_bound(system, g, freq, csd, noise_psd, duration_s)
            bound = shape_bound(system, g, freq, csd, noise_psd, duration_s, mac_required=mac_required)
            crb[i], mac[i] = bound.crb, float(np.max(bound.expected_mac))
            prob[i] = float(np.max(bound.mac_probability))
    labels, k = [], 0
    for g in inband:
        m = len(system.lam[g])
        labels.append(f"{k + 1}" if m == 1 else f"{k + 1}-{k + m}")
        k += m
    exc = system.excited[inband]
    reasons = tuple(observability_reason(bool(e), c, mac_probability=p, expected_mac=a, tolerance=tolerance,
                                         confidence=confidence, mac_required=mac_required)
                    for e, c, a, p in zip(exc, crb, mac, prob, strict=True))
    return Observability(frequency_hz=system.natural_hz[inband], damping_ratio=system.damping[inband], excited=exc,
                         crb=crb, snr=snr, observable=np.array([not r for r in reasons], bool),
                         labels=tuple(labels), channels=tuple(s.channel for s in motion), duration_s=float(duration_s),
                         sample_rate_hz=float(sample_rate_hz), noise=float(noise), tolerance=tolerance,
                         confidence=confidence, crb_known_shapes=known, expected_mac=mac, reasons=reasons,
                         mac_required=mac_required, mac_probability=prob)


def observability_reason(excited: bool, crb: float, *, mac_probability: float, expected_mac: float = math.nan,
                         tolerance: float = 0.01, confidence: float = 3.0, mac_required: float = 0.9) -> str:
    """Why a group is not observable, naming the bound that fails ("" when it is observable).

    The frequency is determined when ``confidence * crb <= tolerance``; the shape when the bound's
    probability of reaching ``mac_required`` is at least :func:`coverage` of ``confidence``, the
    frequency rule's own probability.

    >>> observability_reason(True, 0.0007, mac_probability=0.41, expected_mac=0.93)
    'shape not determined: MAC >= 0.9 with probability <= 0.41 < 0.997 (expected MAC <= 0.93)'
    >>> observability_reason(True, 0.005, mac_probability=1.0)
    'frequency not determined: 3 sigma_f / f = 1.50 % > 1 %'
    """
    if not excited:
        return "not excited"
    why = []
    if not confidence * crb <= tolerance:  # NaN or infinite: not determined
        why.append(f"frequency not determined: {confidence:g} sigma_f / f = {100 * confidence * crb:.2f} % "
                   f"> {100 * tolerance:g} %")
    need = coverage(confidence)
    if not mac_probability >= need:
        shown = math.nan if math.isnan(mac_probability) else math.floor(mac_probability * 1000.0) / 1000.0
        chance = "< 0.001" if shown == 0.0 else f"<= {shown:g}"
        why.append(f"shape not determined: MAC >= {mac_required:g} with probability {chance} < {need:.3f}"
                   + ("" if expected_mac != expected_mac else f" (expected MAC <= {expected_mac:.2f})"))
    return "; ".join(why)


def status_with_reason(status: str, frequency_hz: float, observability: Observability | None) -> str:
    """A comparison's ``status`` of the group at ``frequency_hz``, "not observable" with the reason
    of ``observability`` in parentheses (the bound that fails).

    >>> status_with_reason("identified", 9.35, None)
    'identified'
    """
    if status != "not observable" or observability is None or not observability.reasons:
        return status
    k = observability.at(frequency_hz)
    return status if k is None or not observability.reasons[k] else f"{status} ({observability.reasons[k]})"
