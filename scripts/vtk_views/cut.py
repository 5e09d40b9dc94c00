import vtk, json, math, sys
sc=json.load(open(sys.argv[1])); c=sc["camera"]
r=vtk.vtkXMLUnstructuredGridReader(); r.SetFileName(sc["mesh"]); r.Update(); g=r.GetOutput()
cp=c["position"]; fp=c["focal_point"]; d=[fp[k]-cp[k] for k in range(3)]; dist=math.sqrt(sum(x*x for x in d)); n=[x/dist for x in d]
pl=vtk.vtkPlane(); pl.SetOrigin(*[cp[k]+0.35*dist*n[k] for k in range(3)]); pl.SetNormal(*[-x for x in n])
ex=vtk.vtkExtractGeometry(); ex.SetInputData(g); ex.SetImplicitFunction(pl); ex.ExtractInsideOn(); ex.ExtractBoundaryCellsOff(); ex.Update()
w=vtk.vtkXMLUnstructuredGridWriter(); w.SetFileName(sys.argv[2]); w.SetInputData(ex.GetOutput()); w.Write()
sc["mesh"]=sys.argv[2]; json.dump(sc,open(sys.argv[3],"w")); print(ex.GetOutput().GetNumberOfCells())
