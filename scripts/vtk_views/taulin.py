import json, sys, math, numpy as np
# rewrite a scene so that SCENE.md's a-linear rule reproduces VTK's tau-linear interpolation (dense points)
s=json.load(open(sys.argv[1])); tf=s["transfer_function"]; op=tf["opacity_points"]
xs=op[0::2]; taus=[-math.log1p(-min(a,0.999999)) for a in op[1::2]]
lo,hi=xs[0],xs[-1]; X=np.unique(np.concatenate([np.linspace(lo,hi,2001),xs]))
T=np.interp(X,xs,taus); A=1-np.exp(-T)
tf["opacity_points"]=[v for p in zip(X.tolist(),A.tolist()) for v in p]
json.dump(s,open(sys.argv[2],"w"))
