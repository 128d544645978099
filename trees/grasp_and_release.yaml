# The grasp itself, shared by every strategy (no root: included by common.yaml and breyer_nbv.yaml):
# execute the selected grasp (grasp_pose), then release and update what the robot believes (O', the
# grasp buffer, the failure memory) whether the attempt held something or not.
tree: grasp_and_release

subtrees:
  # Execute the selected grasp, then release and update beliefs (and the failure memory) either way.
  GraspAndRelease:
    Selector:
      name: GraspAndRelease
      memory: true
      children:
        - Sequence:
            name: GraspHeld
            memory: true
            children:
              - ExecuteGrasp: {name: ExecuteGrasp}
              - ReleaseObject: {name: PlaceAside}
        - ReleaseObject: {name: ClearFailedAttempt}
