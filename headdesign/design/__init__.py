"""Stage 1, the design: what the head is made of and how it is put together.

Takes in design and catalogue files (TOML, SI but for ``*_deg`` angles), or a design file that
names any URDF and maps its joints and frames to the roles. Gives out a validated :class:`Design`
(components, layout, assembly principle, joint limits), its :class:`Assembly` (every component
placed on a link, with its solids and mass properties composed by ``pin.Inertia`` algebra) and
its generated URDF (yourdfpy objects, round-trip checked with Pinocchio); or a validated
:class:`UrdfDesign` (the URDF held to our physical checks, its role map checked against it).
Imports no other stage.

Modules: :mod:`~.components` (the parts and their shapes), :mod:`~.mesh` (a part's shape and
mass properties from a mesh or STEP file), :mod:`~.inertia` (solids, composition,
physical checks), :mod:`~.assembly` (placing the parts; layout feasibility), :mod:`~.description`
(:class:`Design` and its dotted-path variations), :mod:`~.design_file` (reading the files),
:mod:`~.urdf` (Design -> URDF and ``--check``), :mod:`~.urdf_design` (a URDF as a design; the
physical checks of foreign URDFs).
"""

from .assembly import COLORS, LINKS, Assembly, JointSpec, Part, build_assembly, check_layout, stack_reaches
from .components import COMPONENTS, BracedFrame, Camera, Catalogue, Component, PoseModule, Servo, TransmissionFrame
from .description import JOINTS, PRINCIPLES, Design, JointLimits, Layout
from .design_file import SCHEMA_VERSION, find_design_files, load_design, load_designs
from .mesh import MESH_FORMATS, MESH_UNITS, STEP_FORMATS, MeshShape, load_mesh_shape
from .inertia import Solid, check_inertia_tensor, check_spatial_inertia, compose, split_by_plane
from .urdf import build_robot, build_urdf, check_urdf_dir, check_urdf_round_trip, urdf_path, write_urdf
from .urdf_design import OPTICAL_FRAMES, ROLES, LinkInertial, UrdfDesign, check_urdf_file

__all__ = [
    "COLORS", "COMPONENTS", "JOINTS", "LINKS", "PRINCIPLES", "SCHEMA_VERSION",
    "OPTICAL_FRAMES", "ROLES",
    "Assembly", "BracedFrame", "Camera", "Catalogue", "Component", "Design", "JointLimits", "JointSpec", "Layout", "LinkInertial", "Part",
    "MESH_FORMATS", "MESH_UNITS", "STEP_FORMATS", "MeshShape",
    "PoseModule", "Servo", "Solid", "TransmissionFrame", "UrdfDesign",
    "build_assembly", "build_robot", "build_urdf", "check_inertia_tensor", "check_layout", "check_spatial_inertia",
    "check_urdf_dir", "check_urdf_file", "check_urdf_round_trip", "compose", "find_design_files", "load_design", "load_designs", "load_mesh_shape", "split_by_plane",
    "stack_reaches", "urdf_path", "write_urdf",
]
