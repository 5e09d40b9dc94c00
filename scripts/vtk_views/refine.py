import vtk, numpy as np, sys
from vtk.util.numpy_support import vtk_to_numpy as v2n, numpy_to_vtk as n2v
r=vtk.vtkXMLUnstructuredGridReader(); r.SetFileName(sys.argv[1]); r.Update(); g=r.GetOutput()
pts=v2n(g.GetPoints().GetData()).astype(float); f=v2n(g.GetPointData().GetArray(sys.argv[3])).astype(float)
conn=v2n(g.GetCells().GetConnectivityArray()).reshape(-1,4)
edges={}; P=list(pts); F=list(f)
def mid(a,b):
    k=(min(a,b),max(a,b))
    if k not in edges:
        edges[k]=len(P); P.append((pts[a]+pts[b])/2); F.append((f[a]+f[b])/2)
    return edges[k]
T=[]
for a,b,c,d in conn:
    ab,ac,ad,bc,bd,cd=mid(a,b),mid(a,c),mid(a,d),mid(b,c),mid(b,d),mid(c,d)
    T+= [(a,ab,ac,ad),(ab,b,bc,bd),(ac,bc,c,cd),(ad,bd,cd,d),(ab,ac,ad,bd),(ab,ac,bc,bd),(ac,ad,bd,cd),(ac,bc,bd,cd)]
ug=vtk.vtkUnstructuredGrid(); p=vtk.vtkPoints(); p.SetData(n2v(np.array(P))); ug.SetPoints(p)
ca=vtk.vtkCellArray(); ca.SetData(4, n2v(np.array(T,dtype=np.int64).ravel(),deep=1, array_type=vtk.VTK_ID_TYPE)) if False else None
ca=vtk.vtkCellArray()
off=n2v(np.arange(0,4*len(T)+1,4,dtype=np.int64),deep=1); cn=n2v(np.array(T,dtype=np.int64).ravel(),deep=1)
ca.SetData(off,cn); ug.SetCells(vtk.VTK_TETRA,ca)
arr=n2v(np.array(F)); arr.SetName(sys.argv[3]); ug.GetPointData().AddArray(arr)
w=vtk.vtkXMLUnstructuredGridWriter(); w.SetFileName(sys.argv[2]); w.SetDataModeToBinary(); w.SetInputData(ug); w.Write()
print(len(T),"tets",len(P),"points")
