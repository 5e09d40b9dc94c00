import json, numpy as np, subprocess, os
from PIL import Image
P="/work/wt-views/target/release/pbvr"; env=dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW="vtkOSOpenGLRenderWindow")
W,H=240,160; ps=1.3; bg=np.array([0.2,0.4,0.8])
cam={"position":[0,0,10],"focal_point":[0,0,0],"view_up":[0,1,0],"parallel_scale":ps}
tfs={"E1":{"range":[-6,6],"rgb_points":[-6,0.0,0.2,1.0, 6,1.0,0.8,0.0],"opacity_points":[-6,0.3,6,0.3],"unit_distance":1.0},
     "E2":{"range":[-6,6],"rgb_points":[-6,0.9,0.5,0.1, 6,0.9,0.5,0.1],"opacity_points":[-6,0.0,6,0.6],"unit_distance":1.0}}
def closed(tf, x, y, mode):
    z=np.linspace(1,-1,200001); s=x+2*y+3*z; dz=2/200000
    r=tf["rgb_points"]; c0=np.array(r[1:4]); c1=np.array(r[5:8]); u=(s+6)/12
    c=np.outer(1-u,c0)+np.outer(u,c1)
    a0,a1=tf["opacity_points"][1],tf["opacity_points"][3]
    if mode=="scene": tau=-np.log(1-((1-u)*a0+u*a1))
    else: tau=(1-u)*(-np.log(1-a0))+u*(-np.log(1-a1))   # VTK: tau points interpolated linearly
    D=np.concatenate([[0],np.cumsum((tau[1:]+tau[:-1])/2*dz)])
    f=c*(tau*np.exp(-D))[:,None]; C=((f[1:]+f[:-1])/2*dz).sum(0)
    return 255*(C+np.exp(-D[-1])*bg)
for name,tf in tfs.items():
    json.dump({"mesh":"/tmp/views/block.vtu","field":"linear","camera":cam,"image":{"width":W,"height":H,"background":list(bg)},"transfer_function":tf},open(f"{name}.json","w"))
    subprocess.run(["/opt/vtkenv/bin/python","/work/shared/datasets/make/render_scene_vtk.py",f"{name}.json",f"{name}_vtkh.png"],env=env,capture_output=True)
    subprocess.run(["/opt/vtkenv/bin/python","/work/shared/datasets/make/render_scene_vtk.py",f"{name}.json",f"{name}_vtkl.png","--integrator","linear"],env=env,capture_output=True)
    subprocess.run([P,"render",f"{name}.json","--method","raycast","-o",f"{name}_rc.png"],capture_output=True)
    ims={k:np.asarray(Image.open(f"{name}_{k}.png").convert("RGB")).astype(float) for k in ["vtkh","vtkl","rc"]}
    # interior pixels: world x=(i+0.5-W/2)*2ps/H
    errs={k:[] for k in ["rc_scene","vtkh_scene","vtkh_taulin","vtkl_scene","vtkl_taulin","rc_taulin"]}
    print(name)
    for (i,j) in [(120,80),(100,60),(140,100),(105,95),(135,65)]:
        x=(i+0.5-W/2)*2*ps/H; y=-(j+0.5-H/2)*2*ps/H
        cs=closed(tf,x,y,"scene"); ct=closed(tf,x,y,"taulin")
        print(f"  px({i},{j}) x={x:.3f} y={y:.3f} closed SCENE {np.round(cs,1)} tau-linear {np.round(ct,1)} | ours {ims['rc'][j,i]} vtk-hom {ims['vtkh'][j,i]} vtk-lin {ims['vtkl'][j,i]}")
    for a in ["rc","vtkh","vtkl"]:
        d=ims[a]-ims["rc"]
        m=np.zeros((H,W),bool); m[int(H/2-0.75*H/2/ps*1):int(H/2+0.75*H/2/ps), int(W/2-0.75*H/2/ps):int(W/2+0.75*H/2/ps)]=True
        print("  interior mean signed diff",a,"- ours:",d[m].mean(0).round(2)," rms",np.sqrt((d[m]**2).mean()).round(2))
