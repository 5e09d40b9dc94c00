import json, copy
base=json.load(open("/work/shared/scenes/rfa_small.json"))
base["mesh"]="/work/shared/datasets/rfa.vtu"; base.pop("pbvr",None)
def put(name, pos=None, fp=None, up=None, ang=None, bg=None, size=(240,180)):
    s=copy.deepcopy(base); c=s["camera"]
    if pos: c["position"]=pos
    if fp: c["focal_point"]=fp
    if up: c["view_up"]=up
    if ang: c["view_angle"]=ang
    if bg: s["image"]["background"]=bg
    s["image"]["width"],s["image"]["height"]=size
    json.dump(s,open(f"/tmp/views/{name}.json","w"),indent=1)
put("v_shared")                                   # shared camera at 240x180
put("v_offaxis",[-20,45,-35],[3,-2,4],[0.3,0.2,1],50)
put("v_bg",bg=[0.2,0.1,0.3])
put("v_both",[-20,45,-35],[3,-2,4],[0.3,0.2,1],50,[0.2,0.1,0.3])
put("v_wide",[30,30,40],[0,0,-5],[-1,0.5,0.2],60,[0.1,0.3,0.2],size=(240,160))
put("v_close",[25,-10,8],[-2,1,0],[0,0.3,1],40,size=(240,160))
