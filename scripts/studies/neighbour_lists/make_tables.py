"""Tables for NEIGHBOUR_LISTS.md from the bench JSON files."""
import json, os, sys
runs = {'v1 N=32000': 'bench_N32000.json', 'v1 N=4000': 'bench_N4000.json',
        'v2 N=32000': 'v2/bench_N32000.json', 'v2 N=4000': 'v2/bench_N4000.json'}
data = {k: json.load(open(f)) for k, f in runs.items() if os.path.exists(f)}
base = data['v1 N=32000']
for phi in (0.1, 0.3):
    rows = [r for r in base if r['phi'] == phi]
    a = rows[0]['a']
    print(f"\n### phi = {phi}\n")
    # (a) summary over all its stretches
    import numpy as np
    ev = np.mean([r['a']['ev_per_coll'] for r in rows]); x = np.mean([r['a']['other_per_coll'] for r in rows])
    st = np.mean([r['a']['stale_per_coll'] for r in rows]); te = np.mean([r['a']['tests_per_coll'] for r in rows])
    ra = {k: np.median([r['rate_a_med'] for r in d if r['phi'] == phi]) for k, d in data.items()}
    print(f"(a) unit cells (w = {1.0024 if phi == 0.1 else 1.0059}): events/coll {ev:.3f} = 1 + {x:.3f} crossings "
          f"(straight-line {rows[0]['cross_pred_straight']:.3f}) + {st:.3f} stale; pair tests/coll {te:.1f}; "
          f"27-cell population {rows[0]['list_len_a']:.2f} others; rate (median) " +
          ", ".join(f"{k}: {v:.3g}/s" for k, v in ra.items()) + "\n")
    hdr = ("| delta | list len | events/coll (b) | rebuilds/coll | straight-line 4 lambda/delta | meas/pred "
           "| stale/coll | pair tests/coll | build tests/coll | " + " | ".join(f"b/a rate {k} med [min,max]" for k in data) + " |")
    print(hdr)
    print("|" + "---|" * (hdr.count("|") - 1))
    for r in rows:
        b = r['b']
        cells = []
        for k, d in data.items():
            m = [q for q in d if q['phi'] == phi and abs(q['delta'] - r['delta']) < 1e-9]
            cells.append(f"{m[0]['ratio_med']:.2f} [{m[0]['ratio_min']:.2f}, {m[0]['ratio_max']:.2f}]" if m else "-")
        print(f"| {r['delta']} | {r['list_len']:.2f} | {b['ev_per_coll']:.3f} | {b['other_per_coll']:.3f} | "
              f"{r['rebuild_pred_straight']:.3f} | {b['other_per_coll']/r['rebuild_pred_straight']:.3f} | "
              f"{b['stale_per_coll']:.3f} | {b['tests_per_coll']:.1f} | {b['build_tests_per_coll']:.1f} | "
              + " | ".join(cells) + " |")
print("\n### checks (worst over all (phi, delta) blocks)\n")
for k, d in data.items():
    for phi in (0.1, 0.3):
        rr = [r for r in d if r['phi'] == phi]
        n = 6 * phi / 3.141592653589793; chi = (1 - phi / 2) / (1 - phi) ** 3
        om = 4 * 3.141592653589793 ** 0.5 * n * chi
        dE = max(max(r['check_a']['dE'], r['check_b']['dE']) for r in rr)
        md = min(min(r['check_a']['mind'], r['check_b']['mind']) for r in rr)
        hp = all(r['check_a']['heap'] and r['check_b']['heap'] for r in rr)
        sv = max(r['check_b']['shell_viol'] for r in rr)
        oa = [r['check_a']['omega'] / om - 1 for r in rr]; ob = [r['check_b']['omega'] / om - 1 for r in rr]
        print(f"{k} phi={phi}: max |dE/E| {dE:.1e}; min pair distance {md:.15f}; queue ok {hp}; "
              f"max (|r-R| - delta/2) {sv:.1e}; omega/omega_Enskog - 1: (a) {min(oa):+.4f}..{max(oa):+.4f}, "
              f"(b) {min(ob):+.4f}..{max(ob):+.4f}")
