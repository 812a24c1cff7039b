"""Measure: SVD of the weighted basis against the thesis's normal equations (Eq. 3.9).

For the weighted least-squares methods (ssph, dtm4) at rising order on poisson2d (629 nodes),
prints the largest local condition number and the L2 error of each local solve, side by side.
"""

from __future__ import annotations

from dtmgen.runtime import LocalSystemError, solve

CASES = (
    ("ssph", 2, 4.0),
    ("ssph", 4, 5.0),
    ("ssph", 6, 6.0),
    ("dtm4", 2, 4.0),
    ("dtm4", 4, 4.0),
    ("dtm4", 6, 5.0),
    ("dtm4", 8, 5.0),
)


def run(method, order, rho, local_solve):
    try:
        r = solve(
            "poisson2d",
            method=method,
            order=order,
            spacing=0.25,
            kernel="rsgf",
            parameter=rho,
            local_solve=local_solve,
            max_condition=1e30,
        )
        return f"{r.max_local_condition:10.3g} {r.l2_error_percent:12.4g}"
    except LocalSystemError as exc:
        return f"{'refused':>23} ({str(exc)[:40]})"


def main() -> None:
    print(f"{'method':<6} {'order':>5} {'rho':>4} | {'svd: cond':>10} {'L2 %':>12} | {'normal: cond':>10} {'L2 %':>12}")
    for method, order, rho in CASES:
        print(
            f"{method:<6} {order:>5} {rho:>4g} | {run(method, order, rho, 'svd')} | {run(method, order, rho, 'normal')}"
        )


if __name__ == "__main__":
    main()
