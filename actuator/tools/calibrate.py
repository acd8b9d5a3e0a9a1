#!/usr/bin/env python3
"""Calibration search used to set the [calibrated] values of config/actuator.toml.

It writes candidate parameter files (motor R/Kt/J, lever ratio via the no-spring torque margin
`beta`, spring geometry/preload/rate, PID gains, diaphragm table shapes), runs the `calib`
example on each (`cargo build --release -p dct-actuator --example calib` with
CARGO_TARGET_DIR=target/actuator first) and scores the paper's targets in units of the issue's
tolerances (step times +-10 %, spring reductions +-5 points, torque savings +-5 points), with
penalties when the no-spring actuator cannot follow the 3000 N profile, when the assist moment
stops growing over the travel, or when the downward diaphragm has no real falling segment.

  python3 actuator/tools/calibrate.py rand SEED N            # random search
  python3 actuator/tools/calibrate.py local SEED N START.json # local search from a point
  python3 actuator/tools/calibrate.py holdout SPLIT SEED NRAND NLOCAL OUT.toml
      # fit on a subset of the paper's results only and predict the rest (issue 14): SPLIT
      # "savings" fits the step times and spring reductions and holds out the four torque
      # savings and their growth with the force; "upward" fits the upward diaphragm's five
      # figures and holds out the downward one's (its hump A, c1 is fixed at the centre of
      # its search range: no upward figure depends on it). A random search of NRAND points,
      # then NLOCAL local steps from the best; OUT.toml is the fitted parameter file,
      # actuator/tests/holdout.rs evaluates it for the README.

The point the shipped config came from (rounded to 4 significant digits):
  {"R": 0.1349, "kt": 0.02783, "J": 5.889e-05, "beta": 0.6925, "pre": 173.7, "kp": 62.44,
   "kdr": 0.03548, "kir": 20.04, "sk": 0.5279, "ex": 0.3807, "A": 879.7, "c1": 1.181,
   "d": 0.04205, "rr": 0.6673, "ab": 0.0231, "k": 3900.0}
"""
import re,subprocess,sys,os,math,random
HERE=os.path.dirname(os.path.abspath(__file__))
ROOT=os.path.dirname(os.path.dirname(HERE))
base=open(os.path.join(HERE,'..','config','actuator.toml')).read()
CALIB=os.environ.get('DCT_CALIB',os.path.join(ROOT,'target','actuator','release','examples','calib'))
TMP=os.environ.get('TMPDIR','/tmp')
S36=2.0*36/(2*math.pi)*10/50
def tables(sk,ex,A,c1,scale):
    grid=sorted(set([0.125*i for i in range(27)]+[S36,round(sk,4)]))
    fn=lambda s: 0 if s<=sk else 3000*((s-sk)/(S36-sk))**ex
    up=lambda s: fn(s)+120*s
    dn=lambda s: up(s)+A*(math.exp(-((s-c1)/0.6)**2)-0.9*math.exp(-((s-2.6)/0.45)**2))*min(1,s/0.25)
    tr="["+", ".join("%.5f"%(s*scale) for s in grid)+"]"
    f=lambda g: "["+", ".join("%.1f"%g(s) for s in grid)+"]"
    txt=("[diaphragm.upward]\ntravel_mm      = %s\nnormal_force_n = %s\npiston_force_n = %s\n\n[diaphragm.downward]\ntravel_mm      = %s\nnormal_force_n = %s\npiston_force_n = %s\n"
         %(tr,f(fn),f(up),tr,f(fn),f(dn)))
    slope=(dn(S36+0.01)-dn(S36-0.01))/0.02
    ss=[i*0.01 for i in range(1,330)]
    ipk=max(range(len(ss)),key=lambda i: dn(ss[i]) if ss[i]<=S36 else -1)
    drop=dn(ss[ipk])-min(dn(v) for v in ss[ipk:] if v<=2.9)
    if drop<300 or slope>-500: slope=1e9
    return txt,slope
def mk(x):
    s=base
    kt=x['kt']; ratio=1.1575/(8*kt*x['beta']-0.0105)
    if ratio<=0: return None,None
    R=x['R']
    vals={'resistance_ohm':R,'inductance_h':R*1e-3,'torque_constant_nm_per_a':kt,'preload_n':x['pre'],
          'position_kp_a_per_rad':x['kp'],'position_kd_a_s_per_rad':x['kp']*x['kdr'],'position_ki_a_per_rad_s':x['kp']*x['kir'],
          'current_kp_v_per_a':R*3,'current_ki_v_per_a_s':R*3000,'arm_piston_m':x['ab']/ratio,'arm_slider_m':x['ab'],'pivot_distance_m':x['d'],'arm_m':x['d']*x['rr']}
    for k,v in vals.items():
        s,n=re.subn(r'(?m)^(%s\s*=\s*)\S+'%k, r'\g<1>%.6g'%v, s, count=1); assert n==1,k
    s,n=re.subn(r'(?m)^(inertia_kg_m2\s*=\s*)\S+', r'\g<1>%.6g'%x['J'], s, count=1)
    s,n=re.subn(r'(?m)^(stiffness_n_per_m\s*=\s*)\S+', r'\g<1>%.6g'%x['k'], s, count=1); assert n==1
    # assist moment must grow over the travel (paper: aiding force grows with the lever angle)
    d=x['d']; rr=x['d']*x['rr']; phimax=11.459e-3/x['ab']
    def mom(ph):
        l=math.sqrt(d*d+rr*rr-2*d*rr*math.cos(ph)); f=max(0,x['pre']-x['k']*(l-(d-rr))); return f*d*rr*math.sin(ph)/l
    grows=all(mom(phimax*(i+1)/20)>mom(phimax*i/20) for i in range(20))
    txt,slope=tables(x['sk'],x['ex'],x['A'],x['c1'],5.0/ratio)
    i=s.index('[diaphragm.upward]'); s=s[:i]+txt
    if not grows: slope=1e9
    return s,slope
def run(x):
    s,slope=mk(x)
    if s is None: return None,None
    fn=os.path.join(TMP,'calib_%d.toml'%os.getpid()); open(fn,'w').write(s)
    out=subprocess.run([CALIB,fn],capture_output=True,text=True)
    line=[l for l in out.stdout.splitlines() if l.startswith('RES')]
    if not line: return None,slope
    return [float(v) for v in line[0].split()[1:]],slope
def errs(r):
    e=[(r[0]-160)/16,(r[1]-205)/20.5,(r[8]-180)/18,(r[9]-220)/22,
       ((1-r[0]/r[1])*100-24)/5,((1-r[8]/r[9])*100-19)/5,(r[2]-30)/5,(r[3]-30)/5,(r[10]-30)/5,(r[11]-30)/5]
    return e
def score(r,slope):
    if r is None or any(v!=v for v in r): return 1e9
    pen=0
    if r[4]<2940 or r[12]<2940: pen+=100
    if not (r[7]>r[6]*1.1>0 and r[15]>r[14]*1.1>0): pen+=30
    if slope>-300: pen+=100
    e=errs(r)
    return sum(v*v for v in e)+10*sum(max(0,abs(v)-0.9)**2 for v in e)+pen
space={'R':(0.1,0.8),'kt':(0.014,0.04),'J':(1.5e-5,1e-4),'beta':(0.6,0.88),'pre':(300,6000),'kp':(5,40),'kdr':(0.02,0.08),'kir':(2,15),
       'sk':(0.05,0.5),'ex':(0.7,1.3),'A':(800,2000),'c1':(1.0,1.6),'d':(0.03,0.08),'rr':(0.3,0.9),'ab':(0.02,0.06),'k':(1000,30000)}
# Parameters searched on a linear scale; the others on a log scale.
LIN={'ex','c1','beta','rr'}
def sample():
    """A random point of `space`."""
    return {k:(random.uniform(a,b) if k in LIN else math.exp(random.uniform(math.log(a),math.log(b)))) for k,(a,b) in space.items()}
def perturb(x):
    """A local search's step from `x`."""
    y={k:(v+random.gauss(0,0.03)*(space[k][1]-space[k][0]) if k in LIN else v*math.exp(random.gauss(0,0.05))) for k,v in x.items()}
    y['R']=max(y['R'],0.12); y['ab']=max(y['ab'],0.02)
    return y
NAMES=['up with','up without','down with','down without','up reduction','down reduction',
       'up saving engage','up saving release','down saving engage','down saving release']
SPLITS={'savings':[0,1,2,3,4,5],'upward':[0,1,4,6,7]}
HELD_FIXED={'upward':{'A':math.sqrt(800*2000),'c1':1.3}}
def score_on(r,slope,fit):
    """score() restricted to the fitted figures: the held-out ones, and the growth of the
    saving when the savings are held out, do not count; the feasibility and shape
    constraints (no-spring follows 3000 N, a falling downward segment) always do."""
    if r is None or any(v!=v for v in r): return 1e9
    pen=0
    if r[4]<2940 or r[12]<2940: pen+=100
    if 6 in fit and not (r[7]>r[6]*1.1>0): pen+=30
    if 8 in fit and not (r[15]>r[14]*1.1>0): pen+=30
    if slope>-300: pen+=100
    e=errs(r); e=[e[i] for i in fit]
    return sum(v*v for v in e)+10*sum(max(0,abs(v)-0.9)**2 for v in e)+pen
def holdout(split,seed,nrand,nlocal,out):
    import json
    fit=SPLITS[split]; fixed=HELD_FIXED.get(split,{}); random.seed(seed)
    best,x=1e18,None
    for it in range(nrand+nlocal):
        y=sample() if it<nrand or x is None else perturb(x)
        y.update(fixed)
        r,sl=run(y); sc=score_on(r,sl,fit)
        if sc<best:
            best,x=sc,y
            print(it,round(sc,3),[round(v,2) for v in errs(r)],flush=True)
    r,_=run(x); e=errs(r)
    print('point',json.dumps({k:float('%.4g'%v) for k,v in x.items()}))
    for i,n in enumerate(NAMES):
        print('%-20s %-8s %+.2f tolerances'%(n,'fitted' if i in fit else 'held out',e[i]))
    txt,_=mk(x)
    head=('# Held-out calibration (issue 14), split "%s": fitted on %s only.\n'
          '# python3 actuator/tools/calibrate.py holdout %s %d %d %d %s\n# point %s\n'
          %(split,', '.join(NAMES[i] for i in fit),split,seed,nrand,nlocal,os.path.relpath(out,ROOT) if os.path.isabs(out) else out,
            json.dumps({k:float('%.4g'%v) for k,v in x.items()})))
    open(out,'w').write(head+txt)
if __name__=='__main__':
    mode=sys.argv[1]
    if mode=='holdout':
        if len(sys.argv)!=7 or sys.argv[2] not in SPLITS:
            sys.exit('usage: calibrate.py holdout savings|upward SEED NRAND NLOCAL OUT.toml')
        holdout(sys.argv[2],int(sys.argv[3]),int(sys.argv[4]),int(sys.argv[5]),sys.argv[6]); sys.exit(0)
    random.seed(int(sys.argv[2])); N=int(sys.argv[3])
    if mode=='local':
        import json; x=json.load(open(sys.argv[4]))
    else:
        x=sample()
    r,sl=run(x); best=score(r,sl)
    for it in range(N):
        y=perturb(x) if mode=='local' else sample()
        r,sl=run(y); s=score(r,sl)
        if s<best:
            best=s; x=y
            import json; json.dump(x,open(os.path.join(TMP,'best_%s_%s.json'%(mode,sys.argv[2])),'w'))
            print(it,round(s,3),r,[round(v,2) for v in errs(r)],flush=True)
