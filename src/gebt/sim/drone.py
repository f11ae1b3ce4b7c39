"""The drone (SPEC 2): the constants of its particle model, in one place. The kernel's response step, the
pure-Python reference episode, the perturbation model's nominal values and `simulate`'s time-step check read
them from here; the equations themselves are the kernel's (`_respond`, `_move`) and, written independently,
the reference's."""

K_V = 2.0  # 1/s, the speed response (Swarmulator's particle model): u += K_V (u_c - u) dt
K_R = 10.0  # 1/s, the yaw-rate response
V_MAX = 1.0  # m/s, the limit of each of the body speeds u and v
R_MAX = 3.0  # rad/s, the yaw-rate limit
# s: a move of at most sqrt(2) V_MAX x dt stays below the 0.14 m that would jump a thin wall
MAX_DT = 0.09
