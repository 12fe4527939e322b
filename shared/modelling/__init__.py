"""Control-mesh modelling on the numpy core: what the add-on's modelling operators call.

* :mod:`.hex_recovery` — hexahedra from a mesh's edge graph after any topology edit;
* :mod:`.extrusion` — walls from quad surfaces (extrude N layers, or between two surfaces);
* :mod:`.surface_projection` — closest points on a triangle mesh;
* :mod:`.surface_fit` — move control nodes so the *derived Hermite surface* fits a target.
* :mod:`.loop_cut` — a Loop Cut of surface quads propagated through the hexahedra (edge ring in 3-D),
  from :mod:`.edge_ring` (which edges are cut, and where) and :mod:`.cell_grid` (cells split).
"""
