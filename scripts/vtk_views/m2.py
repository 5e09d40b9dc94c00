import sys, numpy as np
from PIL import Image
exec(open('fit.py').read().split("vtk=np.asarray")[0])
vtk=np.asarray(Image.open(sys.argv[1]).convert("RGB")).astype(float)
hi=np.asarray(Image.open(sys.argv[2]).convert("RGB")).astype(float)
H,W,_=vtk.shape; s=hi.shape[0]//H
def at(x,y): # our continuous coords
    return np.stack([map_coordinates(hi[...,k],[s*y-0.5,s*x-0.5]) for k in range(3)],-1)
def psnr(a,b): return 10*np.log10(255**2/np.mean((a-b)**2))
j,i=np.mgrid[0:H,0:W].astype(float)
print("centres      ", psnr(vtk,np.round(at(i+0.5,j+0.5))))
print("corners (i,j+1)", psnr(vtk,np.round(at(i,j+1))))
# corner samples k (x=k), l (py=H-l, l bottom-up) ; display resample t=(X+0.5)(W-1)/W
K,L=np.mgrid[0:H,0:W]; corner=at(L.astype(float), H-K.astype(float))  # corner[l_row=K (bottom-up index), k]
Y=H-1-j; tx=(i+0.5)*(W-1)/W - 0.5 + 0.5; ty=(Y+0.5)*(H-1)/H
# texel k centre at texcoord k+0.5 -> value corner[k]; bilinear at texcoord t: index t-0.5
def bil(img,ty,tx):
    return np.stack([map_coordinates(img[...,k],[ty-0.5,tx-0.5]) for k in range(3)],-1)
for name,(txx,tyy) in {"tex stretch (X+.5)(W-1)/W +.5":((i+0.5)*(W-1)/W+0.5,(Y+0.5)*(H-1)/H+0.5),
                      "tex 1:1":(i+0.5,Y+0.5), "tex (X+.5)(W-1)/W":((i+0.5)*(W-1)/W,(Y+0.5)*(H-1)/H)}.items():
    print(name, psnr(vtk,np.round(bil(corner,tyy,txx))))
