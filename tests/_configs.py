"""Configs shared by several tests (one copy each)."""

# issue 10 item 1 ("false-cert-d1"): certified with U_2 = 13.946 < k_2 = 14.5 before the fix
# (a constant gradient d(dq_i)/d(de_i) = 1, a Python int in the generated code, was taken for a
# structural zero); the Pinocchio reference: |rho_2| = 14.839 (+ 1 with tau_d) at
# t = 0.43648, m1 = 13.50015, p2 = 8.03493, e = (2.00396, 1.31490), de = (7.02000, 1.83935)
FALSE_CERT_D1 = {
    "name": "false-cert-d1",
    "model": {"gravity": 9.81, "links": [
        {"mass": 14.210680848948163, "length": 0.8295648102020167, "com": 0.8295648102020167,
         "inertia": 0.0, "viscous": 3.3169785942664616, "coulomb": 6.132084879178424},
        {"mass": 1.5451705086128342, "length": 0.7137480989756605, "com": 0.09193741205053332,
         "inertia": 0.0, "viscous": 8.534672302368886, "coulomb": 5.973921113844493}]},
    "uncertainty": {"tie_com": True, "params": ["m1", "p2"], "default_relative": 0.0,
                    "relative": {"m1": 0.05}, "absolute": {"p2": [5.973921113844493, 8.034930102988744]}},
    "trajectory": {"q_d": ["0.0 + 0.8147*sin(2*pi*1*t/1.68 + (-1.5916))",
                           "0.0 + 0.5136*sin(2*pi*1*t/1.68 + (1.2243))"],
                   "t_range": [0.0, 1.68], "periodic": True},
    "disturbance": {"bound": 1.0},
    "initial_error": {"e": [0.0191, 0.026], "de": [0.0115, 0.055]},
    "gains": {"kp": 34.766, "kv": 19.839, "k": [200.0, 14.5]},
    "simulation": {"enabled": False},
}
