"""Prints one size's row block of the scaling benchmark from provenance.json and summary.json."""
import json
import sys

out, millions, lines = sys.argv[1], sys.argv[2], sys.argv[3]
prov = json.load(open(f"{out}/out/provenance.json"))
summary = json.load(open(f"{out}/out/summary.json"))
soundings = sum(s.get("soundings", 0) for s in summary["sessions"].values())
print(f"\n### {millions}: {lines} lines per session, {soundings:,} soundings ingested")
print("| stage | wall s | CPU s | M soundings / wall s | peak RSS MB |")
print("|---|---:|---:|---:|---:|")
cpu_total = 0.0
peak_mb = 0.0
for st in prov["stages"]:
    if st["stage"] == "simulate":
        continue
    wall, cpu = st["wall_s"], st.get("cpu_s") or float("nan")
    rss = (st.get("peak_rss_bytes") or float("nan")) / 1e6
    rate = soundings / wall / 1e6 if wall > 0 else float("nan")
    print(f"| {st['node']} | {wall:.2f} | {cpu:.2f} | {rate:.2f} | {rss:.0f} |")
    if cpu == cpu:
        cpu_total += cpu
    if rss == rss:
        peak_mb = max(peak_mb, rss)
# The forced run's wall time (the simulation was cached; stages that overlapped count once);
# the CPU sum covers only the stages that ran alone; the peak is the largest of theirs (the
# engine resets the kernel's high-water mark when a stage starts alone, so a whole-process
# maximum such as /usr/bin/time's would report only the last stage's).
wall_total = prov["wall_s"]
print(f"| **pipeline, simulation excluded** | **{wall_total:.2f}** | ({cpu_total:.2f}, stages alone) | "
      f"**{soundings / wall_total / 1e6:.2f}** | {peak_mb:.0f} (largest) |")
