"""The exponent caps of the exponential laws, shared by the numpy laws and their numba loops.

An exponent beyond these is a wild Newton iterate, not physiology: clipping keeps exp() finite
(physiology.md §1.6 "exponential overflow") and the line search then rejects the step. Kept in a
module of their own so that :mod:`.compiled` (numba) and the laws import them without importing
each other.
"""

GUCCIONE_Q_MAX = 200.0  # Q of W = C/2 (e^Q − 1)
HO_EXP_MAX = 200.0  # b (I1 − 3) and bf (I4 − 1)² of Holzapfel–Ogden
