# Building blocks shared by the shipped strategies (no root: included by the strategy files).
# FetchTarget: the grasp cycle of the paper (§IV). Return to the start view, then seek a grasp: every
# tick observe (AMOV3D, grasp generation, RT-UMGF fusion), choose the focus (the target if it is known
# in O', else the object the VLM says hides it), choose what to grasp now (what a recovery chose to
# remove; else, rule i, what lies on the focus; else the focus), improve the view until it is final
# (the criteria already hold, or V-NBV around the High occluders stagnated, or there is nothing to
# plan), and grasp when the criteria hold for an executable grasp. When they do not hold at the final
# view, Recover chooses another object or view; nothing that failed here is tried again (the failure
# memory). After every grasp, release and start the next cycle; stop when the target is held, or with
# the reason once everything was tried.
tree: common

parameters:
  q_max: 0.5              # execution criterion i: quality of the best fused grasp
  kappa_max: 30.0         # execution criterion ii: vMF precision of its baseline
  kappa_criterion: true   # false: criterion ii never holds, grasp only at a final view (w/o GF)
  success_calibration: "" # `grasps calibrate` JSON: criteria i+ii become p(success|q*,kappa*) >= p_success_min
  p_success_min: 0.8      # with a calibration: smallest predicted success probability before a final view
  fuse: true              # RT-UMGF fusion across views (false: latest frame only)
  seek_budget_s: 30.0     # sim time to find a grasp in one cycle before starting over
  start_view: initial     # view each cycle starts from: initial (45 deg) or top_down
  view_planning: true     # High occluders trigger V-NBV (false: the start view is final)
  radius_m: 0.30          # V-NBV hemisphere radius R_s around the focus (public code: 0.3 m)
  cycles: 12              # failed cycles (no grasp found in budget) tolerated before giving up
  recoveries: 12          # recoveries (another object or view) within one cycle
  fallback_view: top_down # the fixed view a recovery may look from (initial or top_down)
  keep_out_of_unseen: true # fingers stay near the target's lowest seen point if its lower part was never seen

subtrees:
  FetchTarget:
    Selector:
      name: FetchTarget
      memory: false
      children:
        - CheckBlackboardFlag: {name: TargetHeld, key: target_held}
        - Sequence:
            name: FetchUntilEverythingTried
            memory: false
            children:
              - SomethingLeftToTry: {name: SomethingLeftToTry}
              - Retry:
                  name: StartOverAfterFailedCycle
                  num_failures: "${cycles}"
                  child:
                    Repeat:
                      name: GraspUntilTargetHeld
                      num_success: -1
                      child:
                        subtree: GraspCycle

  GraspCycle:
    Sequence:
      name: GraspCycle
      memory: true
      children:
        - MoveToView: {name: ReturnToStartView, view: "${start_view}"}
        - SetBlackboard: {name: NoRemovalTargetYet, key: removal_id, value: null}
        - Timeout:
            name: SeekBudget
            duration_s: "${seek_budget_s}"
            child:
              RecoveryNode:
                name: SeekWithRecovery
                num_retries: "${recoveries}"
                children:
                  - subtree: SeekGrasp
                  - subtree: Recover
        - include: {file: grasp_and_release.yaml, subtree: GraspAndRelease}

  # Succeeds when an executable grasp meeting the criteria is selected; RUNNING while the view improves;
  # fails at a final view without one (then Recover runs).
  SeekGrasp:
    Sequence:
      name: SeekGrasp
      memory: false
      children:
        - subtree: Observe
        - subtree: ChooseFocus
        - subtree: ChooseGraspTarget
        - subtree: ImproveViewUntilFinal
        - subtree: GraspReady

  Observe:
    Sequence:
      name: Observe
      memory: false
      children:
        - CaptureFrame: {name: Capture}
        # AMOV3D and grasp generation both work on the frame alone: at the same time on two threads
        - Concurrent:
            name: PerceiveFrame
            children:
              - UpdateObjectList: {name: AMOV3D}
              - GenerateGrasps: {name: GenerateGrasps}
        - FuseGrasps: {name: FuseGrasps, fuse: "${fuse}"}

  # §IV-B3: the target if it is known in O', else the object the VLM says most likely hides it.
  ChooseFocus:
    Selector:
      name: ChooseFocus
      memory: false
      children:
        - Sequence:
            name: FocusOnTarget
            memory: false
            children:
              - TargetKnown: {name: TargetKnown}
              - SetFocus: {name: FocusTarget, inputs: {object_id: target_id}}
        - Sequence:
            name: FocusOnOccluder
            memory: true
            children:
              - FindOccluder: {name: AskWhatHidesTarget}
              - SetFocus: {name: FocusOccluder, inputs: {object_id: occluder_id}}

  # §IV-C grasp-order rules: a removal target chosen by a recovery first; rule i (the focus lies below
  # another object: grasp the top-most one on it); else the focus itself (rules ii-iv decide the view).
  ChooseGraspTarget:
    Selector:
      name: ChooseGraspTarget
      memory: false
      children:
        - SetGraspTarget: {name: GraspRemovalTarget, inputs: {object_id: removal_id}}
        - Sequence:
            name: RemoveWhatLiesOnFocus
            memory: false
            children:
              - FocusBelowObject: {name: FocusBelowObject}
              - TargetObjectAbove: {name: GraspWhatLiesOnFocus}
        - SetGraspTarget: {name: GraspFocus, inputs: {object_id: focus_id}}

  # §IV-C/D: no better view is needed once criteria i and ii hold; a final view stays final; High
  # occluders (rule iv) -> follow V-NBV until it stagnates, once per object between grasp attempts (a
  # look from another fixed view after the field stagnated without a grasp is final there); otherwise
  # the current view is final.
  ImproveViewUntilFinal:
    Selector:
      name: ImproveViewUntilFinal
      memory: false
      children:
        - GraspCriteriaMet:
            name: CriteriaHoldAlready
            q_max: "${q_max}"
            kappa_max: "${kappa_max}"
            kappa_criterion: "${kappa_criterion}"
            success_calibration: "${success_calibration}"
            p_success_min: "${p_success_min}"
        - ViewFinal: {name: ViewFinal}
        - Sequence:
            name: FollowVNBV
            memory: false
            children:
              - Enabled: {name: ViewPlanningOn, flag: "${view_planning}"}
              - HighOccluderNear: {name: HighOccluderNear}
              - ObjectUntried: {name: FieldNotFollowedYet}
              - MoveAlongField: {name: MoveAlongField, radius_m: "${radius_m}"}
        - SetBlackboard: {name: NothingToPlan, key: at_stagnation, value: true}

  # §IV-D: the criteria hold (at a final view q* > q_max suffices) and the grasp can be executed:
  # reachable, approach free, fingers clear of the neighbours, not a repeat of a failed grasp.
  GraspReady:
    Sequence:
      name: GraspReady
      memory: false
      children:
        - GraspCriteriaMet:
            name: CriteriaHold
            q_max: "${q_max}"
            kappa_max: "${kappa_max}"
            kappa_criterion: "${kappa_criterion}"
            success_calibration: "${success_calibration}"
            p_success_min: "${p_success_min}"
        - SelectGrasp: {name: ExecutableGraspExists, keep_out_of_unseen: "${keep_out_of_unseen}"}

  # Recovery at a final view without a grasp ready: remember that this object had none here, then try
  # the first strategy that has something new to try; a success re-plans (SeekGrasp runs again).
  Recover:
    Sequence:
      name: Recover
      memory: true
      children:
        - RecordNoGraspHere: {name: RememberNoGraspHere}
        - Selector:
            name: NextStrategy
            memory: true
            children:
              # The target (or removal target) has grasps, but every approach hits a neighbour:
              # remove the object the fingers would hit, then re-plan.
              - ChooseBlockingObject: {name: RemoveWhatBlocksTheApproach}
              # No grasp on this object here: look at the same object from the fallback view, once
              # per object (a view costs a second or two, removing another object ten).
              - Sequence:
                  name: LookFromFallbackView
                  memory: true
                  children:
                    - ViewUntried: {name: FallbackViewUntried, view: "${fallback_view}"}
                    - MoveToView: {name: MoveToFallbackView, view: "${fallback_view}"}
              # ... or from the start view, when it was chosen at the fallback view.
              - Sequence:
                  name: LookFromStartView
                  memory: true
                  children:
                    - ViewUntried: {name: StartViewUntried, view: "${start_view}"}
                    - MoveToView: {name: MoveToStartView, view: "${start_view}"}
              # In view from both, but its grasps' approaches are crowded (their quality fell with the
              # blocked bins): remove the neighbour whose seen surface blocks the most bins, then re-plan.
              - Sequence:
                  name: RemoveWhatCrowdsTheApproach
                  memory: true
                  children:
                    - FindApproachBlockers:
                        name: WhatCrowdsTheApproach
                        outputs: {approach_blockers: crowding_blockers}
                    - ChooseBlockingObject:
                        name: RemoveTheMostCrowding
                        inputs: {approach_blockers: crowding_blockers}
              # No grasp on it from either view: the next object of the VLM's ranked removal order
              # that was not tried at this view.
              - Sequence:
                  name: RemoveNextInRankedOrder
                  memory: true
                  children:
                    - AskRemovalOrder: {name: AskRemovalOrder}
                    - ChooseNextRemoval: {name: NextInRemovalOrder}
              # Nothing new left: stop, naming what was tried.
              - ReportEverythingTried: {name: EverythingTried}

blackboard:
  target_held: false
  at_stagnation: false
  current_view: initial
  occluder_id: null
  focus_id: null
  removal_id: null
  removal_order: []
  approach_blockers: {}
  crowding_blockers: {}
  no_grasp_at: []
  failed_grasps: []
  gave_up: null
  vlm_log: []
  camera_path: null
  grasp_quality: {}
