"""The thesis's printed numbers, transcribed: the reference values of the tests and the report.

These are data, not derived quantities: what the thesis printed (with its misprints; see
docs/thesis-errata.md). wncs computes every one of them itself and compares.
"""

from wncs.registry import DelayModel

__all__ = [
    "THESIS_TABLE_4_1",
    "THESIS_TABLE_4_3",
    "THESIS_TABLE_4_3_AVERAGE",
    "THESIS_TABLE_4_3_RANKING",
    "THESIS_TABLE_5_1",
    "THESIS_GAINS",
    "THESIS_EQ_2_44",
    "THESIS_RL_TARGET",
]

#: Table 4.1 as printed: sent byte, t_1 (ms), t_2 (ms), received byte (0 = nothing), t_m (ms), sample (ms).
THESIS_TABLE_4_1 = (
    (50, 0, 23, 0, 0, 0), (60, 23, 45, 0, 20, 20), (70, 45, 74, 50, 40, 40), (80, 74, 83, 60, 60, 60),
    (90, 83, 108, 70, 74, 80), (100, 108, 124, 80, 60, 100), (110, 124, 143, 90, 63, 120),
    (120, 143, 167, 100, 50, 140), (130, 167, 184, 110, 60, 160),
)
#: Table 4.3 as printed (ISE at tau = 0.04, 0.12, 0.24, 0.30, 1 s; the last column, the average, is recomputed).
THESIS_TABLE_4_3 = {
    DelayModel.PADE: (0.0057, 0.0172, 0.0345, 0.0431, 0.1437),
    DelayModel.MARSHALL: (43.9888, 41.6051, 41.1387, 40.9687, 41.8798),
    DelayModel.PRODUCT: (0.0054, 0.0161, 0.0321, 0.0402, 0.1339),
    DelayModel.LAGUERRE: (0.0068, 0.0203, 0.0406, 0.0507, 0.169),
    DelayModel.PAYNTER: (0.0058, 0.0174, 0.0347, 0.0434, 0.1447),
    DelayModel.DFR: (0.0053, 0.016, 0.0319, 0.0399, 0.1331),
}
#: Table 4.3's "AverageISE" column as printed.
THESIS_TABLE_4_3_AVERAGE = {DelayModel.PADE: 0.0592, DelayModel.MARSHALL: 41.321, DelayModel.PRODUCT: 0.05516,
                            DelayModel.LAGUERRE: 0.06964, DelayModel.PAYNTER: 0.05962, DelayModel.DFR: 0.05482}
#: Table 5.1 as printed: (delay s, phase margin deg) of G(s) = 4.159/(s + 3.888).
THESIS_TABLE_5_1 = ((0.0, 159.19), (0.04, 156.68), (0.12, 148.73), (0.18, 144.83), (0.24, 139.30),
                    (0.30, 134.02), (0.40, 126.31), (0.60, 106.0), (1.0, 74.53), (2.0, -10.11))
#: Thesis section 2.6.3: root locus (eq. 2.63-2.66) and tuner (2.6.3.1, 2.7) figures.
THESIS_GAINS = {"rl_zero": 0.54, "rl_K": 19.83, "rl_kp": 10.7, "rl_ki_ts": 9.13, "rl_rise_s": 0.020,
                "tuner_kp": 1.69, "tuner_ki": 7.44, "tuner_rise_s": 0.180}
#: The thesis's eq. 2.44 discrete model 0.0831/(z - 0.92), on which its root locus was drawn.
THESIS_EQ_2_44 = ((0.0, 0.0831), (1.0, -0.92))
#: Root-locus targets of eq. 2.60 (damping, wd/ws).
THESIS_RL_TARGET = (0.94, 0.1)

#: The ranking the thesis states after Table 4.3 (best first).
THESIS_TABLE_4_3_RANKING = (DelayModel.DFR, DelayModel.PRODUCT, DelayModel.PADE, DelayModel.PAYNTER, DelayModel.LAGUERRE)
