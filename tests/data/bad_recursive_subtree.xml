<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <SubTree ID="Outer"/>
  </BehaviorTree>
  <BehaviorTree ID="Outer">
    <Sequence name="Outer">
      <StopBase name="Stop"/>
      <SubTree ID="Inner"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Inner">
    <Fallback name="Inner">
      <SubTree ID="Outer"/>
    </Fallback>
  </BehaviorTree>
</root>
