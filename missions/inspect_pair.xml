<?xml version="1.0" encoding="UTF-8"?>
<!-- A mission written by hand in BehaviorTree.CPP v4's style: two members of a row, each
     in a tree of its own included as a SubTree; a member that is not recognised is noted
     by the fallback and the gripper let go, so the mission goes on to the next one.
     The world (which BT.CPP has no place for) is in the Trusstouch element. -->
<root BTCPP_format="4" main_tree_to_execute="InspectPair">
  <Trusstouch schema="trusstouch-mission/1"
              description="Two members of a row, written as a BT.CPP tree (set 1 model).">
    <World>
      <Member member="L50x50x5" aoa_deg="-40"/>
      <Member member="SHS50x50x4" aoa_deg="30"/>
    </World>
  </Trusstouch>

  <BehaviorTree ID="InspectPair">
    <Sequence name="Inspect the pair">
      <SubTree ID="FirstMember"/>
      <SubTree ID="SecondMember"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="FirstMember">
    <Sequence name="Member 1">
      <MoveToMember index="0"/>
      <Fallback name="Recognise or let go">
        <RecogniseBeam budget="8" out_member="{/inspection/member_1}"
                       out_aoa_deg="{/inspection/aoa_1}"/>
        <Release name="Let go of an unknown member"/>
      </Fallback>
      <Release/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="SecondMember">
    <Sequence name="Member 2">
      <MoveToMember index="1"/>
      <Fallback name="Recognise or let go">
        <RecogniseBeam budget="8" confidence="0.95" out_member="{/inspection/member_2}"/>
        <Release name="Let go of an unknown member"/>
      </Fallback>
      <Release/>
    </Sequence>
  </BehaviorTree>
</root>
