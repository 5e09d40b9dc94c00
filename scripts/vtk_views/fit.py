import sys, numpy as np
from PIL import Image

def map_coordinates(a,yx,order=1,mode='nearest'):
    Y,X=yx; h,w=a.shape
    X=np.clip(X,0,w-1); Y=np.clip(Y,0,h-1)
    x0=np.floor(X).astype(int); y0=np.floor(Y).astype(int)
    x1=np.minimum(x0+1,w-1); y1=np.minimum(y0+1,h-1); fx=X-x0; fy=Y-y0
    return (a[y0,x0]*(1-fx)+a[y0,x1]*fx)*(1-fy)+(a[y1,x0]*(1-fx)+a[y1,x1]*fx)*fy
vtk=np.asarray(Image.open(sys.argv[1]).convert("RGB")).astype(float)
hi=np.asarray(Image.open(sys.argv[2]).convert("RGB")).astype(float)
H,W,_=vtk.shape; s=hi.shape[0]//H
def sample(dx,dy,sx=1.0,sy=1.0):
    # value at low-res continuous coords x = (i+0.5)*? : position = centre + shift, with scale about image centre
    j,i=np.mgrid[0:H,0:W].astype(float)
    x=(i+0.5-W/2)*sx+W/2+dx; y=(j+0.5-H/2)*sy+H/2+dy
    X=s*x-0.5; Y=s*y-0.5
    return np.stack([map_coordinates(hi[...,k],[Y,X],order=1,mode='nearest') for k in range(3)],-1)
def psnr(a,b): return 10*np.log10(255**2/np.mean((a-b)**2))
best=None
for dx in np.arange(-0.75,0.76,0.125):
  for dy in np.arange(-0.75,0.76,0.125):
    p=psnr(vtk,np.round(sample(dx,dy)))
    if best is None or p>best[0]: best=(p,dx,dy)
print("centre shift 0,0:",psnr(vtk,np.round(sample(0,0))),"best shift",best)
p,dx,dy=best
for sc in [1.0, (W-1)/W, W/(W-1)]:
    print("scale",sc, psnr(vtk,np.round(sample(dx,dy,sc,(H-1)/H if sc<1 else (H/(H-1) if sc>1 else 1)))))
