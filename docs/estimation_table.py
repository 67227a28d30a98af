"""The load's estimation error against the IMU grade, a load sensor and the fix rate
(BENCHMARKS.md "Estimation in the loop"): the Fig. 4 catch flown by the digital LQR on
the estimate, calm and outdoors, N seeds each (default 20). Run from the repository
after `cargo build --release`: `python3 docs/estimation_table.py 20`."""
import csv
import math
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
B = os.path.join(ROOT, "target", "release", "slung")
TMP = tempfile.mkdtemp()
base_flight = open(os.path.join(ROOT, "scenarios", "flight", "outdoor.toml")).read()
def flight(seed, wind=True):
    lines=[]
    skip=False
    for l in base_flight.splitlines():
        if l.startswith('[flight.noise]'): skip=True; continue
        if l.startswith('[') and not l.startswith('[flight.noise]'): skip=False
        if skip: continue
        if not wind and l.startswith('[flight.wind]'): break
        if l.startswith('seed'): l='seed = %d'%seed
        lines.append(l)
    return '\n'.join(lines)+'\n'
def sensors(grade, fix_rate=None, load=False):
    t=open(os.path.join(ROOT, 'scenarios', 'sensors', '%s.toml'%grade)).read()
    if fix_rate: t=t.replace('fix_rate = 100.0','fix_rate = %s'%fix_rate)
    if load: t+='\n[sensors.load]\nfix_rate = 50.0\nfix_position_noise = 0.005\n'
    return t
def run(name, seed, grade, fix_rate=None, load=False, wind=True):
    fp=os.path.join(TMP,'f_%s_%d.toml'%(name,seed)); sp=os.path.join(TMP,'s_%s.toml'%name); out=os.path.join(TMP,'o_%s_%d.csv'%(name,seed))
    open(fp,'w').write(flight(seed, wind)); open(sp,'w').write(sensors(grade, fix_rate, load))
    r=subprocess.run([B,'simulate','--controller','dlqr','--integral','1e4','--flight',fp,'--sensors',sp,'--start','slack-drop','0.3','--t-final','10','--out',out],capture_output=True,text=True)
    if r.returncode!=0: return None
    rows=list(csv.DictReader(open(out)))
    errs=[]; fin=None
    for row in rows:
        t=float(row['t'])
        e=math.sqrt(sum((float(row['load.'+a])-float(row['est.load.'+a]))**2 for a in 'xyz'))
        if t>=4.0: errs.append(e)
    os.remove(out)
    return math.sqrt(sum(e*e for e in errs)/len(errs)), max(errs)
configs=[]
for wind in [False, True]:
    for g in ['crazyflie','pixhawk','tactical']:
        for load in [False, True]:
            configs.append(('%s_%s_%s'%(g,'load' if load else 'none','wind' if wind else 'calm'), g, None, load, wind))
    for fr in [10,30]:
        configs.append(('pixhawk_fix%d_%s'%(fr,'wind' if wind else 'calm'), 'pixhawk', '%d.0'%fr, False, wind))
N=int(sys.argv[1]) if len(sys.argv)>1 else 20
for name,g,fr,load,wind in configs:
    res=[run(name,s,g,fr,load,wind) for s in range(N)]
    ok=[r for r in res if r]
    rms=[r[0] for r in ok]; mx=[r[1] for r in ok]
    print('%-28s runs %d  rms median %.2e  90%% %.2e  worst-max %.2e  (fails %d)'%(name,len(ok),statistics.median(rms),sorted(rms)[int(0.9*len(rms))-1],max(mx),N-len(ok)),flush=True)
