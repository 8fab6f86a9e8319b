"""Contact laws: the normal force between two discs (or a disc and a wall) as a
function of the overlap delta [m] and the normal approach speed v_n [m/s].

A law is two pieces with one definition each:

* a C header ``pycollide/core/laws/<name>.h`` with ``static inline`` force,
  energy and stiffness functions that every kernel calls (the force pass,
  the energy, the implicit Jacobian);
* a Python class here with the same formulas for arrays (for tests and
  ``check``) and the facts derived from them: natural frequency, damping
  ratio, contact duration, restitution.

``LAWS`` maps a law's name to its class; :func:`law_of` gives the law of a
scene's ``contact`` statement.  ARCHITECTURE.md lists the steps to add one.

>>> law = LinearSpringDashpot(stiffness=1e4, damping=0.0)
>>> round(float(law.contact_duration(m_eff=0.5)), 6)
0.022214
>>> float(law.force(0.01, 0.0)), float(law.energy(0.01))
(100.0, 0.5)
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

__all__ = ["LinearSpringDashpot", "LinearHistoryTangential", "LAWS", "TANGENTIAL_LAWS", "law_of",
           "effective_mass"]


def effective_mass(m1: float, m2: float) -> float:
    """Reduced mass m1 m2 / (m1 + m2) [kg]; an infinite mass (a fixed disc, a wall) gives the other."""
    if math.isinf(m1):
        return float(m2)
    if math.isinf(m2):
        return float(m1)
    return m1 * m2 / (m1 + m2)


class LinearSpringDashpot:
    """F_n = K delta - C v_n while delta > 0 (``laws/linear.h``); U = K delta^2 / 2.

    stiffness K [N/m] > 0, damping C [N s/m] >= 0.  The overlap obeys
    m_eff delta'' + C delta' + K delta = 0 during a contact, a damped linear
    oscillator: omega0 = sqrt(K / m_eff), zeta = C / (2 sqrt(K m_eff)).
    """

    name = "linear-spring-dashpot"
    code = 0        # PYC_LAW_LINEAR in laws/laws.h

    def __init__(self, stiffness: float, damping: float = 0.0):
        self.stiffness_k = float(stiffness)
        self.damping_c = float(damping)

    # -- the law (arrays broadcast; delta <= 0 means no contact) ----------
    def force(self, delta, vn):
        """Normal force on the disc [N], float64 like delta; vn = (v_i - v_j) . n."""
        delta = np.asarray(delta, dtype=np.float64)
        return np.where(delta > 0, self.stiffness_k * delta - self.damping_c * np.asarray(vn), 0.0)

    def energy(self, delta):
        """Stored energy K delta^2 / 2 [J] of one contact, 0 out of contact."""
        delta = np.asarray(delta, dtype=np.float64)
        return np.where(delta > 0, 0.5 * self.stiffness_k * delta * delta, 0.0)

    def stiffness(self, delta):
        """dF/d delta [N/m]: K in contact, 0 out of it (the implicit Jacobian, check's bound)."""
        return np.where(np.asarray(delta) > 0, self.stiffness_k, 0.0)

    # -- facts of one contact of effective mass m_eff [kg] ----------------
    # (m_eff a float or a float64 array; the result has its shape)
    def natural_frequency(self, m_eff):
        """Undamped angular frequency omega0 = sqrt(K / m_eff) [rad/s]."""
        return np.sqrt(self.stiffness_k / m_eff)

    def period(self, m_eff):
        """Undamped period 2 pi sqrt(m_eff / K) [s] of a contact that never opens."""
        return 2.0 * math.pi * np.sqrt(m_eff / self.stiffness_k)

    def damping_ratio(self, m_eff):
        """z = C / (2 sqrt(K m_eff)) (dimensionless; < 1 underdamped)."""
        return self.damping_c / (2.0 * np.sqrt(self.stiffness_k * m_eff))

    def damped_frequency(self, m_eff):
        """omega_d = omega0 sqrt(1 - z^2) [rad/s]; ValueError when z >= 1 (overdamped:
        the contact never separates in this model)."""
        z = self.damping_ratio(m_eff)
        if np.any(z >= 1.0):
            raise ValueError(f"damping ratio z = {np.max(z):g} >= 1: overdamped contact (never "
                             "separates in this model); only z < 1 is supported")
        return self.natural_frequency(m_eff) * np.sqrt(1.0 - z * z)

    def contact_duration(self, m_eff: float) -> float:
        """pi / omega_d [s]: a contact that starts at zero overlap (pi sqrt(m_eff / K) undamped)."""
        return math.pi / self.damped_frequency(m_eff)

    def restitution(self, m_eff: float) -> float:
        """Normal coefficient of restitution exp(-pi z / sqrt(1 - z^2)) of one contact."""
        self.damped_frequency(m_eff)   # rejects z >= 1
        z = self.damping_ratio(m_eff)
        return math.exp(-math.pi * z / math.sqrt(1.0 - z * z))

    @staticmethod
    def damping_for_restitution(e: float, m_eff: float, stiffness: float) -> float:
        """The damping C [N s/m] that gives restitution e (0 < e <= 1) for this contact."""
        if not 0.0 < e <= 1.0:
            raise ValueError(f"restitution must be in (0, 1], got {e!r}")
        ln = math.log(e)
        z = -ln / math.sqrt(math.pi ** 2 + ln * ln)
        return 2.0 * z * math.sqrt(stiffness * m_eff)


class LinearHistoryTangential:
    """The tangential law of ``friction MU [KT [CT]]`` (``laws/tangential.h``):
    Cundall-Strack's spring with history, LAMMPS ``tangential linear_history``.

    One contact carries a tangential displacement xi [m], zero when it forms.
    Per step (:meth:`step`): xi is projected onto the current tangent and
    rescaled to its old length, xi += h v_t, F_t = -KT xi - CT v_t (computed as
    one number along the tangent where xi is turned or 0); where
    |F_t| > MU |F_n|, F_t is scaled to MU |F_n| and xi = -(F_t + CT v_t) / KT
    (0 when KT or MU |F_n| is 0).  Rolling without slipping on an incline of
    angle theta (I = m r^2 / 2) needs tan(theta) <= 3 MU; in gross sliding an
    impact at normal speed v_n changes v_t by 2 MU v_n (e = 1).
    """

    name = "linear-history"
    #: LAMMPS's threshold: xi is re-projected only when |xi . n| KT > EPSILON MU |F_n|
    EPSILON = 1e-10

    def __init__(self, mu: float, stiffness: float, damping: float = 0.0):
        self.mu = float(mu)
        self.stiffness_kt = float(stiffness)
        self.damping_ct = float(damping)

    def step(self, xi, n, vc, fn, h, update=True):
        """One evaluation: (xi', F_t), float64 (..., 2) each, from xi (..., 2) [m],
        the unit normal n (..., 2), the contact velocity vc (..., 2) [m/s], the
        total normal force fn (...) [N] and the step h [s] (update False: xi is
        not advanced, as the engine's evaluations that only read the history).

        An update whose xi is turned onto the tangent t = (-n_y, n_x), or is 0, is
        done along t, as one number (the frame form of ``laws/tangential.h``); the
        others keep the vector form."""
        xi = np.array(xi, dtype=np.float64)
        n = np.asarray(n, dtype=np.float64)
        vc = np.asarray(vc, dtype=np.float64)
        kt, ct = self.stiffness_kt, self.damping_ct
        fscrit = self.mu * np.abs(np.asarray(fn, dtype=np.float64))
        vn = vc[..., 0] * n[..., 0] + vc[..., 1] * n[..., 1]
        vt = vc - vn[..., None] * n
        keep = (kt > 0) & (fscrit > 0)
        neg_inv_kt = -1.0 / (kt if kt > 0 else 1.0)
        if update:
            nny = -n[..., 1]
            rsht = xi[..., 0] * n[..., 0] + xi[..., 1] * n[..., 1]
            prjmag = xi[..., 0] * nny + xi[..., 1] * n[..., 0]
            proj = np.abs(rsht) * kt > self.EPSILON * fscrit
            frame = proj | ((xi[..., 0] == 0.0) & (xi[..., 1] == 0.0))
            # the frame form: s = |xi| sign(xi . t)
            shrmag = np.sqrt(xi[..., 0] * xi[..., 0] + xi[..., 1] * xi[..., 1])
            s = np.where(prjmag > 0, shrmag, np.where(prjmag < 0, -shrmag, 0.0))
            vts = vc[..., 0] * nny + vc[..., 1] * n[..., 0]
            u = s + h * vts
            ctt = ct * vts
            f = (-kt) * u - ctt
            fslide = np.abs(f) > fscrit
            g = np.copysign(fscrit, f)
            z = np.where(keep, (g + ctt) * neg_inv_kt, 0.0)
            fheld = u != 0.0
            f = np.where(fslide, np.where(fheld, g, 0.0), f)
            u = np.where(fslide & fheld, z, u)
            xi_frame = np.stack([u * nny, u * n[..., 0]], axis=-1)
            ft_frame = np.stack([f * nny, f * n[..., 0]], axis=-1)
            xi = xi + h * vt
        # the vector form (LAMMPS's operations)
        ft = (-kt) * xi - ct * vt
        mag = np.sqrt(ft[..., 0] * ft[..., 0] + ft[..., 1] * ft[..., 1])
        slide = mag > fscrit
        has = np.any(xi != 0.0, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = np.where(slide, fscrit * (1.0 / mag), 1.0)
        capped = sc[..., None] * ft
        # (the C code's operations in its order: the same bits)
        xi_slide = np.where(np.asarray(keep)[..., None], (capped + ct * vt) * neg_inv_kt, 0.0)
        ft = np.where((slide & has)[..., None], capped, np.where(slide[..., None], 0.0, ft))
        xi = np.where((slide & has)[..., None], xi_slide, xi)
        if update:
            xi = np.where(frame[..., None], xi_frame, xi)
            ft = np.where(frame[..., None], ft_frame, ft)
        return xi, ft

    def energy(self, xi):
        """KT |xi|^2 / 2 [J] of each contact, xi (..., 2)."""
        xi = np.asarray(xi, dtype=np.float64)
        return 0.5 * self.stiffness_kt * (xi[..., 0] ** 2 + xi[..., 1] ** 2)

    @staticmethod
    def rolling_limit(mu: float) -> float:
        """The steepest incline tan(theta) on which a disc (I = m r^2 / 2) rolls
        without slipping: 3 MU."""
        return 3.0 * mu


#: name -> law class; one line per law
LAWS = {LinearSpringDashpot.name: LinearSpringDashpot}

#: the tangential laws of ``friction`` (one: the scene statement names no law)
TANGENTIAL_LAWS = {LinearHistoryTangential.name: LinearHistoryTangential}


def law_of(contact, stiffness: Optional[float] = None):
    """The law of a scene's ``contact`` statement (a :class:`pycollide.Contact`), with its
    stiffness replaced by ``stiffness`` (a wall's K) when given; None without contact and
    without a stiffness."""
    damping = contact.damping if contact is not None else 0.0
    if stiffness is None:
        if contact is None:
            return None
        stiffness = contact.stiffness
    # the contact statement names the linear spring-dashpot; a law with a
    # keyword of its own is looked up here by that name (ARCHITECTURE.md)
    return LAWS[LinearSpringDashpot.name](stiffness, damping)
